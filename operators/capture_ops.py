"""Capture operators: make a camera rig, and render the take from it into training data."""

from __future__ import annotations

from pathlib import Path

import bpy
from bpy.props import BoolProperty, EnumProperty, FloatProperty, IntProperty, StringProperty

from ..core.cameras import RIG_KINDS
from .edit_ops import _take, _TakeOperator

LIGHTING = (
    ("STUDIO", "Studio", "Key, fill and rim lights"),
    ("ENVIRONMENT", "Environment", "A procedural sky-to-ground environment"),
    ("RANDOM", "Random", "One light per frame, placed by the seed"),
    ("ALBEDO", "Albedo", "The texture itself as emission: images equal the albedo"),
)


class _RigOptions:
    rig_kind: EnumProperty(name="Rig", items=RIG_KINDS, default="NEP")
    count: IntProperty(name="Cameras", default=12, min=1, max=512)
    distance: FloatProperty(name="Distance", default=0.8, min=0.05, subtype="DISTANCE", unit="LENGTH")
    fov: FloatProperty(
        name="Field of View", default=26.0, min=1.0, max=170.0, description="Horizontal, degrees"
    )
    width: IntProperty(name="Width", default=512, min=8, max=16384)
    height: IntProperty(name="Height", default=374, min=8, max=16384)
    arc: FloatProperty(name="Arc", default=120.0, min=1.0, max=360.0, description="Degrees of azimuth")

    def rig(self) -> dict:
        from ..core.cameras import make_rig

        return make_rig(self.rig_kind, self.count, self.distance, self.fov, self.width, self.height, self.arc)


class HEADTAKE_OT_add_rig(_RigOptions, _TakeOperator, bpy.types.Operator):
    """Add a camera rig looking at the head: NeP or ToFu presets, or a custom arc, rings or sphere"""

    bl_idname = "headtake.add_rig"
    bl_label = "Add Camera Rig"
    bl_options = {"REGISTER", "UNDO"}

    def execute(self, context):
        from ..addon import rig_objects

        coll = bpy.data.collections.new("Head Take Rig")
        context.scene.collection.children.link(coll)
        rig = self.rig()
        rig_objects.create_rig(rig, coll, context.scene)
        self.report({"INFO"}, f"Added {len(rig['cameras'])} cameras")
        return {"FINISHED"}


class HEADTAKE_OT_capture(_RigOptions, _TakeOperator, bpy.types.Operator):
    """Render the take from a camera rig with Cycles: colour, mattes, depth, normals, UV, cameras (Esc cancels; run again to resume)"""

    bl_idname = "headtake.capture"
    bl_label = "Capture"
    bl_options = {"REGISTER"}

    directory: StringProperty(name="Folder", subtype="DIR_PATH")
    rig_file: StringProperty(
        name="Rig File",
        subtype="FILE_PATH",
        description="rig.json, cameras.yaml or transforms.json; empty: the rig options",
    )
    frames: StringProperty(
        name="Frames", default="all", description="all, start:stop:step or a,b,c (take frames)"
    )
    samples: IntProperty(name="Samples", default=16, min=1, max=65536)
    denoise: BoolProperty(name="Denoise", default=False)
    seed: IntProperty(name="Seed", default=0, min=0)
    lighting: EnumProperty(name="Lighting", items=LIGHTING, default="STUDIO")
    colour_bits: EnumProperty(name="Colour Bits", items=(("8", "8", ""), ("16", "16", "")), default="8")
    colour_exr: BoolProperty(name="Colour EXR", default=False, description="Also write linear colour as EXR")
    use_edits: BoolProperty(
        name="Edited Take", default=True, description="Capture with the edits (off: the original)"
    )
    shard: StringProperty(name="Shard", default="0/1", description="i/N: this process's share of the jobs")

    _steps = None
    _timer = None

    def _prepare(self, context):
        from ..core import capture
        from ..core.rig import load_rig_file

        s = _take(context).headtake
        rig = load_rig_file(Path(bpy.path.abspath(self.rig_file))) if self.rig_file else self.rig()
        cs = capture.CaptureSettings(
            frames=capture.frame_list(self.frames, s.frame_count),
            samples=self.samples,
            denoise=self.denoise,
            seed=self.seed,
            lighting=self.lighting,
            colour_bits=int(self.colour_bits),
            colour_exr=self.colour_exr,
            use_edits=self.use_edits,
        )
        return s, rig, cs, capture.parse_shard(self.shard)

    def execute(self, context):
        from ..addon import capture_scene
        from ..core.errors import TakeError

        if not self.directory:
            self.report({"ERROR"}, "Head Take: choose a folder to capture into")
            return {"CANCELLED"}
        try:
            s, rig, cs, shard = self._prepare(context)
        except (ValueError, TakeError) as exc:
            self.report({"ERROR"}, f"Head Take: {exc}")
            return {"CANCELLED"}
        wm = context.window_manager
        wm.progress_begin(0, 1)

        def progress(done, total, frame, camera):
            wm.progress_update(done / total)
            print(f"capture: {done}/{total} frame {frame:05d} camera {camera}", flush=True)

        try:
            summary = capture_scene.run_capture(
                context, s, rig, Path(bpy.path.abspath(self.directory)), cs, shard, progress=progress
            )
        except (OSError, ValueError) as exc:
            self.report({"ERROR"}, f"Head Take: capture failed: {exc}")
            return {"CANCELLED"}
        finally:
            wm.progress_end()
        self.report(
            {"INFO"},
            f"Captured {summary['rendered']} images, skipped {summary['skipped']} already done, "
            f"in {summary['seconds']:.1f} s",
        )
        return {"FINISHED"}

    def invoke(self, context, event):
        if not self.directory:
            context.window_manager.fileselect_add(self)
            return {"RUNNING_MODAL"}
        return self._start_modal(context)

    def _start_modal(self, context):
        from ..addon import capture_scene

        try:
            s, rig, cs, shard = self._prepare(context)
        except ValueError as exc:
            self.report({"ERROR"}, f"Head Take: {exc}")
            return {"CANCELLED"}
        self._steps = capture_scene.capture_steps(
            context, s, rig, Path(bpy.path.abspath(self.directory)), cs, shard
        )
        wm = context.window_manager
        self._timer = wm.event_timer_add(0.05, window=context.window)
        wm.progress_begin(0, 1)
        wm.modal_handler_add(self)
        return {"RUNNING_MODAL"}

    def modal(self, context, event):
        wm = context.window_manager
        if event.type == "ESC":
            self._finish(context)
            self.report({"WARNING"}, "Capture cancelled: run it again to resume")
            return {"CANCELLED"}
        if event.type != "TIMER":
            return {"PASS_THROUGH"}
        try:
            step = next(self._steps)
        except StopIteration:
            self._finish(context)
            return {"FINISHED"}
        wm.progress_update(step["done"] / max(step["jobs"], 1))
        context.workspace.status_text_set(f"Head Take capture: {step['done']}/{step['jobs']} (Esc to cancel)")
        if step.get("job") is None:
            self._finish(context)
            self.report({"INFO"}, f"Captured {step['rendered']} images in {step['seconds']:.1f} s")
            return {"FINISHED"}
        return {"RUNNING_MODAL"}

    def _finish(self, context):
        wm = context.window_manager
        if self._steps is not None:
            self._steps.close()
        if self._timer is not None:
            wm.event_timer_remove(self._timer)
        wm.progress_end()
        context.workspace.status_text_set(None)


class HEADTAKE_OT_import_rig(bpy.types.Operator):
    """Create cameras from a calibration: rig.json, an OpenCV FileStorage file (cameras.yaml) or transforms.json"""

    bl_idname = "headtake.import_rig"
    bl_label = "Import Camera Rig"
    bl_options = {"REGISTER", "UNDO"}

    filepath: StringProperty(name="File", subtype="FILE_PATH")

    @classmethod
    def poll(cls, context):
        return context.scene is not None

    def invoke(self, context, event):
        context.window_manager.fileselect_add(self)
        return {"RUNNING_MODAL"}

    def execute(self, context):
        from ..addon import rig_objects
        from ..core.errors import TakeError
        from ..core.rig import load_rig_file

        path = Path(bpy.path.abspath(self.filepath))
        try:
            rig = load_rig_file(path)
        except (TakeError, ValueError, OSError) as exc:
            self.report({"ERROR"}, f"Head Take: {exc}")
            return {"CANCELLED"}
        coll = bpy.data.collections.new(path.stem)
        context.scene.collection.children.link(coll)
        rig_objects.create_rig(rig, coll, context.scene)
        self.report({"INFO"}, f"Imported {len(rig['cameras'])} cameras from {path.name}")
        return {"FINISHED"}


class HEADTAKE_OT_export_rig(bpy.types.Operator):
    """Write the selected cameras (or all) as rig.json, cameras.yaml (OpenCV) and transforms.json"""

    bl_idname = "headtake.export_rig"
    bl_label = "Export Camera Rig"
    bl_options = {"REGISTER"}

    directory: StringProperty(name="Folder", subtype="DIR_PATH")

    @classmethod
    def poll(cls, context):
        return any(o.type == "CAMERA" for o in context.scene.objects)

    def invoke(self, context, event):
        context.window_manager.fileselect_add(self)
        return {"RUNNING_MODAL"}

    def execute(self, context):
        from ..addon import rig_objects
        from ..core import calibration
        from ..core.rig import write_rig

        cams = [o for o in context.selected_objects if o.type == "CAMERA"] or [
            o for o in context.scene.objects if o.type == "CAMERA"
        ]
        cams.sort(key=lambda o: o.name)
        rig = rig_objects.rig_from_cameras(cams, context.scene)
        folder = Path(bpy.path.abspath(self.directory))
        folder.mkdir(parents=True, exist_ok=True)
        write_rig(rig, folder / "rig.json")
        calibration.write_opencv(rig, folder / "cameras.yaml")
        frames = [
            calibration.transforms_frame(c, f"images/{c['name']}/00000.png", 0.0) for c in rig["cameras"]
        ]
        calibration.write_transforms(frames, folder / "transforms.json")
        self.report({"INFO"}, f"Wrote {len(cams)} cameras to {folder}")
        return {"FINISHED"}


classes = (HEADTAKE_OT_add_rig, HEADTAKE_OT_import_rig, HEADTAKE_OT_export_rig, HEADTAKE_OT_capture)
