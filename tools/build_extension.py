"""Build the Head Take extension with Blender's own extension tool: one zip per platform, and a
static extension repository around them.

    .venv/bin/python tools/build_extension.py [--output-dir dist]

Fetches the wheels the manifest lists into ./wheels (pip download, exact versions, each for the
platform its file name names), builds the warp's node groups into assets/warp_nodes.blend,
validates the source tree, builds dist/headtake-<version>-<platform>.zip for every platform the
manifest lists (`blender_ext.py build --split-platforms`: each zip holds only its platform's
wheels), writes dist/index.json and dist/index.html (`blender_ext.py server-generate`) so the
folder can be hosted as a Remote Repository, and prints the zips' paths.
"""

from __future__ import annotations

import argparse
import importlib.util
import subprocess
import sys
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
# Blender 5.0 runs Python 3.11; the wheels are CPython builds for it (or pure Python).
PYTHON = ["--python-version", "3.11", "--implementation", "cp"]
# The zip the tests, demo and benchmarks install: the platform this project is developed on.
HOST_PLATFORM = "linux-x64"


def blender_ext_tool() -> Path:
    spec = importlib.util.find_spec("bpy")
    if spec is None or spec.origin is None:
        sys.exit("build_extension: bpy is not installed in this Python; run tools/setup.sh")
    tool = Path(spec.origin).parent / "5.0" / "scripts" / "addons_core" / "bl_pkg" / "cli" / "blender_ext.py"
    if not tool.is_file():
        sys.exit(f"build_extension: {tool} not found in the bpy wheel")
    return tool


def run(command: list[str], what: str) -> None:
    """Run a build step; on failure exit with its output, which names the file at fault."""
    result = subprocess.run(command, capture_output=True, text=True)
    if result.returncode != 0:
        sys.exit(f"build_extension: {what} failed:\n{result.stdout[-4000:]}{result.stderr[-4000:]}")


def wheel_platform_tags(wheel_name: str) -> list[str]:
    """The platform tags of a wheel's file name: ['win_amd64'], ['any'], or several when compressed
    (manylinux_2_17_x86_64.manylinux2014_x86_64)."""
    return Path(wheel_name).stem.split("-")[-1].split(".")


def fetch_wheels(manifest: dict) -> None:
    """Download each wheel the manifest lists that ./wheels lacks, for its own platform."""
    for rel in manifest.get("wheels", []):
        wheel = ROOT / rel
        if wheel.is_file():
            continue
        dist, version = wheel.name.split("-")[:2]
        platform = [a for tag in wheel_platform_tags(wheel.name) if tag != "any" for a in ("--platform", tag)]
        wheel.parent.mkdir(parents=True, exist_ok=True)
        before = set(wheel.parent.iterdir())
        print(f"build_extension: fetching {wheel.name}", flush=True)
        result = subprocess.run(
            [
                sys.executable,
                "-m",
                "pip",
                "download",
                "--quiet",
                "--disable-pip-version-check",
                "--no-deps",
                "--only-binary=:all:",
                *platform,
                *PYTHON,
                "-d",
                str(wheel.parent),
                f"{dist}=={version}",
            ],
            capture_output=True,
            text=True,
        )
        if not wheel.is_file():
            got = sorted(p.name for p in set(wheel.parent.iterdir()) - before)
            sys.exit(
                f"build_extension: pip did not produce {wheel.name} (it produced {got or 'nothing'}):\n"
                f"{result.stderr[-2000:]}"
            )


def zip_name(manifest: dict, platform: str) -> str:
    """The file name `blender_ext.py build --split-platforms` gives a platform's zip."""
    return f"{manifest['id']}-{manifest['version']}-{platform.replace('-', '_')}.zip"


def build_all(output_dir: Path) -> dict[str, Path]:
    """Build one zip per platform of the manifest into output_dir and make output_dir a static
    extension repository (index.json, index.html); return {platform: zip path}."""
    manifest = tomllib.loads((ROOT / "blender_manifest.toml").read_text())
    fetch_wheels(manifest)
    run([sys.executable, str(ROOT / "tools" / "build_node_assets.py")], "building the node assets")
    tool = blender_ext_tool()
    run([sys.executable, str(tool), "validate", str(ROOT)], "validating the source tree")
    output_dir.mkdir(parents=True, exist_ok=True)
    # A Blender repository lists one version per platform: older zips of ours (or unsplit ones) would clash.
    for old in output_dir.glob(f"{manifest['id']}-*.zip"):
        old.unlink()
    run(
        [
            sys.executable,
            str(tool),
            "build",
            "--split-platforms",
            "--source-dir",
            str(ROOT),
            "--output-dir",
            str(output_dir),
        ],
        "building the zips",
    )
    zips = {platform: output_dir / zip_name(manifest, platform) for platform in manifest["platforms"]}
    missing = [str(path) for path in zips.values() if not path.is_file()]
    if missing:
        sys.exit(f"build_extension: Blender's tool did not write {missing}")
    run(
        [sys.executable, str(tool), "server-generate", "--repo-dir", str(output_dir), "--html"],
        "writing the repository index",
    )
    return zips


def build(output_dir: Path) -> Path:
    """Build everything into output_dir (see build_all) and return the zip for this machine, linux-x64."""
    return build_all(output_dir)[HOST_PLATFORM]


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
    output_dir = parser.parse_args().output_dir.resolve()
    for path in build_all(output_dir).values():
        print(path)
    print(output_dir / "index.json")


if __name__ == "__main__":
    main()
