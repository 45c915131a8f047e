"""Build the Head Take extension zip with Blender's own extension tool.

    .venv/bin/python tools/build_extension.py [--output-dir dist]

Fetches the wheels the manifest lists into ./wheels (pip download, exact versions, linux-x64),
builds the warp's node groups into assets/warp_nodes.blend, validates the source tree, builds
dist/headtake-<version>.zip and prints its path.
"""

from __future__ import annotations

import argparse
import importlib.util
import subprocess
import sys
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
PLATFORM = ["--platform", "manylinux2014_x86_64", "--python-version", "3.11", "--implementation", "cp"]


def blender_ext_tool() -> Path:
    spec = importlib.util.find_spec("bpy")
    if spec is None or spec.origin is None:
        sys.exit("build_extension: bpy is not installed in this Python; run tools/setup.sh")
    tool = Path(spec.origin).parent / "5.0" / "scripts" / "addons_core" / "bl_pkg" / "cli" / "blender_ext.py"
    if not tool.is_file():
        sys.exit(f"build_extension: {tool} not found in the bpy wheel")
    return tool


def fetch_wheels(manifest: dict) -> None:
    for rel in manifest.get("wheels", []):
        wheel = ROOT / rel
        if wheel.is_file():
            continue
        dist, version = wheel.name.split("-")[:2]
        wheel.parent.mkdir(parents=True, exist_ok=True)
        print(f"build_extension: fetching {wheel.name}", flush=True)
        subprocess.run(
            [
                sys.executable,
                "-m",
                "pip",
                "download",
                "--quiet",
                "--disable-pip-version-check",
                "--no-deps",
                "--only-binary=:all:",
                *PLATFORM,
                "-d",
                str(wheel.parent),
                f"{dist}=={version}",
            ],
            check=True,
            stderr=subprocess.DEVNULL,
        )
        if not wheel.is_file():
            sys.exit(f"build_extension: pip did not produce {wheel.name}")


def build(output_dir: Path) -> Path:
    manifest = tomllib.loads((ROOT / "blender_manifest.toml").read_text())
    fetch_wheels(manifest)
    subprocess.run(
        [sys.executable, str(ROOT / "tools" / "build_node_assets.py")],
        check=True,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    tool = blender_ext_tool()
    subprocess.run([sys.executable, str(tool), "validate", str(ROOT)], check=True)
    output_dir.mkdir(parents=True, exist_ok=True)
    subprocess.run(
        [sys.executable, str(tool), "build", "--source-dir", str(ROOT), "--output-dir", str(output_dir)],
        check=True,
        stdout=subprocess.DEVNULL,
    )
    zips = sorted(output_dir.glob(f"{manifest['id']}-{manifest['version']}*.zip"))
    if not zips:
        sys.exit(f"build_extension: no zip in {output_dir}")
    return zips[-1]


MODULE = "bl_ext.user_default.headtake"


def build_and_install(work: Path):
    """Build the zip into work/dist, install and enable it in this process's Blender (from factory
    settings; BLENDER_USER_RESOURCES chooses the user folder), and return the extension's package."""
    import importlib

    import bpy

    zip_path = build(work / "dist")
    bpy.ops.wm.read_factory_settings(use_empty=True)
    result = bpy.ops.extensions.package_install_files(
        filepath=str(zip_path), repo="user_default", enable_on_install=True
    )
    if result != {"FINISHED"}:
        sys.exit(f"build_extension: installing {zip_path} failed: {result}")
    return importlib.import_module(MODULE)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--output-dir", type=Path, default=ROOT / "dist")
    print(build(parser.parse_args().output_dir.resolve()))


if __name__ == "__main__":
    main()
