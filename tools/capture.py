"""Capture a take headless: render multi-view training data with Cycles, no screen needed.

    .venv/bin/python tools/capture.py TAKE_DIR OUT_DIR [--rig FILE | --preset NEP|TOFU]
        [--blend FILE] [--frames all|start:stop:step|a,b,c] [--samples 16] [--denoise]
        [--lighting STUDIO|ENVIRONMENT|RANDOM|ALBEDO] [--seed 0] [--colour-bits 8|16] [--colour-exr]
        [--original] [--shard i/N] [--deterministic] [--rig-frame N]
        [--frame-split every:K|last:N|segments:train=a,b;val=c;test=d]

TAKE_DIR is a take folder (take.json); with --blend, a .blend holding an imported (and maybe edited)
take is opened instead. The rig is a rig.json, an OpenCV calibration (cameras.yaml) or a
transforms.json; by default NeP's 12-camera preset, placed around the take's head as it is on
take frame --rig-frame (default: the scene's current frame; 0 for a take folder). Views whose matte
is empty are printed and listed in the manifest. Run it again to resume a killed capture; run
shards 0/N .. N-1/N in parallel (processes or machines) to split the work.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "tools"))


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("take", type=Path)
    parser.add_argument("out", type=Path)
    parser.add_argument("--rig", type=Path)
    parser.add_argument("--preset", default="NEP", choices=("NEP", "TOFU"))
    parser.add_argument("--blend", type=Path)
    parser.add_argument("--frames", default="all")
    parser.add_argument("--samples", type=int, default=16)
    parser.add_argument("--denoise", action="store_true")
    parser.add_argument("--lighting", default="STUDIO", choices=("STUDIO", "ENVIRONMENT", "RANDOM", "ALBEDO"))
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--colour-bits", type=int, default=8, choices=(8, 16))
    parser.add_argument("--colour-exr", action="store_true")
    parser.add_argument("--original", action="store_true", help="capture the take without its edits")
    parser.add_argument("--shard", default="0/1")
    parser.add_argument("--deterministic", action="store_true", help="one render thread: bit-exact passes")
    parser.add_argument("--rig-frame", type=int, help="take frame whose head the preset is placed around")
    parser.add_argument(
        "--frame-split",
        default="",
        help="also split by frame: every:K, last:N, or segments:train=a,b;val=c;test=d (take.json segments)",
    )
    args = parser.parse_args(argv)

    import package

    headtake = package.load()
    import bpy

    if args.blend:
        bpy.ops.wm.open_mainfile(filepath=str(args.blend))
    else:
        bpy.ops.wm.read_factory_settings(use_empty=True)
    headtake.register()
    try:
        from headtake.addon import capture_scene, rig_objects
        from headtake.core import cameras, capture
        from headtake.core.errors import TakeError
        from headtake.core.rig import load_rig_file

        if not args.blend:
            bpy.ops.headtake.import_take(filepath=str(args.take / "take.json"))
        coll = next((c for c in bpy.data.collections if c.headtake.is_take), None)
        if coll is None:
            print("capture: no take in the scene", file=sys.stderr)
            return 2
        s = coll.headtake
        head = None  # a rig file is used as it is, lit as before
        if args.rig:
            rig = load_rig_file(args.rig)
        else:
            frame = (
                rig_objects.current_take_frame(bpy.context.scene, s)
                if args.rig_frame is None
                else args.rig_frame
            )
            rig, head = rig_objects.place_around_head(bpy.context, s, cameras.PRESETS[args.preset](), frame)
            print(
                f"capture: {args.preset} rig around the head on frame {frame}: centre "
                f"{', '.join(f'{c:.3f}' for c in head.centre)} m, {head.scale:.2f} times the sample head"
            )
        cs = capture.CaptureSettings(
            frames=capture.frame_list(args.frames, s.frame_count),
            samples=args.samples,
            denoise=args.denoise,
            seed=args.seed,
            lighting=args.lighting,
            colour_bits=args.colour_bits,
            colour_exr=args.colour_exr,
            use_edits=not args.original,
            deterministic=args.deterministic,
            frame_split=args.frame_split,
        )
        shard = capture.parse_shard(args.shard)
        started = time.perf_counter()

        def progress(done, total, frame, camera):
            rate = done / max(time.perf_counter() - started, 1e-9) * 60
            print(
                f"capture: {done}/{total} frame {frame:05d} camera {camera} ({rate:.1f} images/min)",
                flush=True,
            )

        summary = capture_scene.run_capture(
            bpy.context, s, rig, args.out.resolve(), cs, shard, progress=progress, around=head
        )
    except (TakeError, ValueError, OSError) as exc:
        print(f"capture: {exc}", file=sys.stderr)
        return 1
    finally:
        headtake.unregister()
    warning = capture.empty_views_warning(summary["empty_views"], summary["jobs"])
    if warning:
        print(f"capture: warning: {warning}", file=sys.stderr)
    print(
        f"capture: {summary['rendered']} rendered, {summary['skipped']} already there, "
        f"{'complete' if summary['complete'] else 'incomplete'}, {summary['seconds']:.1f} s -> {args.out}"
        + (f" ({len(summary['empty_views'])} views empty)" if warning else "")
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
