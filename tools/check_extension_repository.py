"""Add a built extension repository to a fresh user folder of this Python's bpy as a Remote
Repository (a file:// URL), sync it, install Head Take from it, and optionally take an update.

    PYTHON tools/check_extension_repository.py REPO_DIR WORK_DIR [UPDATE_ZIP]

REPO_DIR is a folder tools/build_extension.py wrote (zips and index.json). With UPDATE_ZIP, the
zip of a newer version replaces the old zip of its platform in REPO_DIR and the index is regenerated,
as a studio publishing a release would (a Blender repository lists one version per platform);
Blender must then see one update, install it and keep the extension enabled.

Meant for a Python holding bpy alone (an artist's Blender), run as a subprocess so the caller's
Blender is untouched. Nothing goes online: every repository with a non-file:// URL is disabled
first. Prints one JSON object of findings; exits non-zero on the first failed check.
"""

from __future__ import annotations

import importlib
import json
import os
import shutil
import subprocess
import sys
import tomllib
from pathlib import Path

repo_dir, work = Path(sys.argv[1]).resolve(), Path(sys.argv[2]).resolve()
update_zip = Path(sys.argv[3]).resolve() if len(sys.argv) > 3 else None
os.environ["BLENDER_USER_RESOURCES"] = str(work / "blender_user")  # before bpy reads it
import bpy  # noqa: E402

REPO_MODULE = "studio"
MODULE = f"bl_ext.{REPO_MODULE}.headtake"
findings: dict = {}


def check(condition, what):
    if not condition:
        print(json.dumps({"failed": what, **findings}, default=str))
        sys.exit(1)


def installed_manifest(directory: str) -> dict:
    """The installed extension's manifest with `[build.generated]` applied, as Blender reads it."""
    manifest = tomllib.loads((Path(directory) / "headtake" / "blender_manifest.toml").read_text())
    manifest.update(manifest.get("build", {}).get("generated", {}))
    return manifest


bpy.ops.wm.read_factory_settings(use_empty=True)
prefs = bpy.context.preferences
findings["online_access_at_start"] = bpy.app.online_access
findings["online_access_override"] = bpy.app.online_access_override
findings["disabled_repositories"] = []
for repo in prefs.extensions.repos:
    if repo.use_remote_url and not repo.remote_url.startswith("file://"):
        repo.enabled = False  # so enabling online access below reaches nothing outside this machine
        findings["disabled_repositories"].append(repo.remote_url)

# What an artist does in Preferences > Get Extensions > Repositories > Add Remote Repository.
repo = prefs.extensions.repos.new(name="Head Take (studio)", module=REPO_MODULE, remote_url=repo_dir.as_uri())
directory = repo.directory
findings["remote_url"] = repo.remote_url
# repo_index counts enabled repositories only; the directory names this one without that arithmetic.
check(bpy.ops.extensions.repo_sync(repo_directory=directory) == {"FINISHED"}, "sync the repository")
synced = json.loads((Path(directory) / ".blender_ext" / "index.json").read_text())
findings["synced_platforms"] = sorted(p for item in synced["data"] for p in item.get("platforms", []))
check(any(item["id"] == "headtake" for item in synced["data"]), "the synced index lists headtake")

try:
    bpy.ops.extensions.package_install(repo_directory=directory, pkg_id="headtake", enable_on_install=True)
    findings["install_without_online_access"] = "ran"
except RuntimeError as ex:  # the operator's poll refuses: it asks for online access whatever the URL
    findings["install_without_online_access"] = str(ex)

prefs.system.use_online_access = True
findings["online_access_after_preference"] = bpy.app.online_access
check(bpy.app.online_access, "online access after setting preferences.system.use_online_access")
result = bpy.ops.extensions.package_install(
    repo_directory=directory, pkg_id="headtake", enable_on_install=True
)
check(result == {"FINISHED"}, f"install from the repository: {result}")
check(MODULE in prefs.addons, "enabled after install")
check(hasattr(bpy.types, "HEADTAKE_PT_take"), "panel registered")
package = importlib.import_module(MODULE)
findings["module_file"] = package.__file__
manifest = installed_manifest(directory)
findings["installed_version"] = manifest["version"]
findings["installed_platforms"] = manifest["platforms"]
findings["installed_wheels"] = [Path(w).name for w in manifest["wheels"]]
import cv2  # noqa: E402

findings["cv2_from"] = cv2.__file__
site = Path(bpy.utils.user_resource("EXTENSIONS")) / ".local"
check(Path(cv2.__file__).resolve().is_relative_to(site.resolve()), "cv2 comes from the installed wheels")

if update_zip is not None:
    import bl_pkg  # Blender's extensions add-on, the code behind Get Extensions

    platform_suffix = update_zip.name.rsplit("-", 1)[1]  # linux_x64.zip
    for old in repo_dir.glob(f"headtake-*-{platform_suffix}"):
        old.unlink()
    shutil.copy2(update_zip, repo_dir / update_zip.name)
    tool = Path(bl_pkg.__file__).parent / "cli" / "blender_ext.py"
    generate = subprocess.run(
        [sys.executable, str(tool), "server-generate", "--repo-dir", str(repo_dir)],
        capture_output=True,
        text=True,
    )
    check(generate.returncode == 0, f"regenerate the index: {generate.stdout}{generate.stderr}")
    check(bpy.ops.extensions.repo_sync(repo_directory=directory) == {"FINISHED"}, "sync again")
    findings["updates_seen"] = bl_pkg.repo_stats_calc_outdated_for_repo_directory(
        bl_pkg.repo_cache_store_ensure(), directory
    )
    check(findings["updates_seen"] == 1, "Blender sees one update")
    check(bpy.ops.extensions.package_upgrade_all() == {"FINISHED"}, "install the update")
    findings["updated_version"] = installed_manifest(directory)["version"]
    check(MODULE in prefs.addons, "still enabled after the update")

findings["ok"] = True
print(json.dumps(findings, default=str))
