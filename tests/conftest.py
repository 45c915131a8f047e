"""Shared fixtures. Core tests need only NumPy; Blender tests run bpy in this process with the real
extension, built from this tree into a zip and installed into a private user folder."""

from __future__ import annotations

import importlib
import os
import sys
import tempfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "tools"))
import package  # noqa: E402

package.load()  # the source tree as the package `headtake`

# Blender reads this once, when bpy is first imported: keep the tests away from the user's files.
_USER = Path(tempfile.mkdtemp(prefix="headtake-tests-"))
os.environ["BLENDER_USER_RESOURCES"] = str(_USER / "blender_user")

EXTENSION_MODULE = "bl_ext.user_default.headtake"

# Markers are applied here, not by hand, so `-m "not blender"` and `-m "not slow"` stay true as tests
# are added. A test runs Blender if it asks (perhaps through another fixture) for the built extension,
# or lives in a Blender test module.
BLENDER_FIXTURES = {"extension_zips", "extension_zip", "installed_extension"}
BLENDER_MODULES = {"test_extension"}
# Slow: Cycles captures and renders, the second Blender, full fits (each a few seconds or more).
SLOW_MODULES = {
    "test_blender_capture",
    "test_blender_fit",
    "test_blender_nep_dataset",
    "test_blender_radiance",
    "test_fit",
    "test_realistic_take",  # builds the 300-frame realistic take (about 20 s an identity)
    "test_blender_realistic",
}
SLOW_TESTS = {
    "test_a_two_worker_dask_capture_is_byte_identical_to_a_serial_one",
    "test_a_worker_killed_mid_job_costs_nothing",
    "test_a_client_killed_mid_capture_leaves_no_process_behind",
    "test_a_job_that_fails_on_every_try_is_named_and_the_rest_finishes",
    "test_capture_on_dask_from_the_panel_reaches_100_percent_with_the_serial_files",
    "test_cancelling_capture_on_dask_stops_the_workers_renders",
    "test_install_enable_use_disable_uninstall_in_an_artists_blender",
    "test_install_and_update_from_the_repository_in_an_artists_blender",
    "test_texture_projected_from_twelve_cycles_views",
    "test_the_triangle_grid_finds_the_exact_closest_point_and_its_proposal_is_conservative",
    "test_modifier_equals_core_on_every_frame",
    "test_bake_writes_the_edited_take",
    "test_core_depth_of_non_planar_quads_matches_cycles",
    "test_placed_points_land_within_2_mm_on_average_from_five_landmarks",
    "test_estimated_landmarks_place_the_points_as_well",
    "test_headless_tool_exports_a_saved_blend_and_a_take_folder",
    "test_closest_points_agree_with_trimesh_on_the_sample_head",
    "test_pp_metrics_remove_a_similarity",
    "test_a_nose_push_tells_the_per_part_story",
    "test_compare_takes_tool_prints_one_json_object",
    "test_the_printed_exports_give_a_remote_worker_the_quiet_settings",
}


def pytest_collection_modifyitems(config, items):
    for item in items:
        module = item.module.__name__.rsplit(".", 1)[-1]
        if (
            module.startswith("test_blender_")
            or module in BLENDER_MODULES
            or BLENDER_FIXTURES & set(item.fixturenames)
        ):
            item.add_marker(pytest.mark.blender)
        if module in SLOW_MODULES or item.originalname in SLOW_TESTS:
            item.add_marker(pytest.mark.slow)


@pytest.fixture(scope="session")
def extension_zips(tmp_path_factory) -> dict[str, Path]:
    """Every platform's zip, {platform: path}, built once, in a folder that is also the extension
    repository (index.json beside the zips)."""
    import build_extension

    return build_extension.build_all(tmp_path_factory.mktemp("dist"))


@pytest.fixture(scope="session")
def extension_zip(extension_zips) -> Path:
    """The zip for this machine (linux-x64), the one the Blender tests install."""
    import build_extension

    return extension_zips[build_extension.HOST_PLATFORM]


@pytest.fixture(scope="session")
def installed_extension(extension_zip):
    import bpy

    bpy.ops.wm.read_factory_settings(use_empty=True)
    result = bpy.ops.extensions.package_install_files(
        filepath=str(extension_zip), repo="user_default", enable_on_install=True
    )
    assert result == {"FINISHED"}
    return importlib.import_module(EXTENSION_MODULE)


@pytest.fixture
def blender(installed_extension):
    """bpy, from factory settings, with the installed extension enabled."""
    import bpy

    bpy.ops.wm.read_factory_settings(use_empty=True)
    bpy.ops.preferences.addon_enable(module=EXTENSION_MODULE)
    assert EXTENSION_MODULE in bpy.context.preferences.addons
    return bpy


@pytest.fixture
def ext(installed_extension):
    """The installed extension's package (its core, addon, sample_scenes modules)."""
    return installed_extension


@pytest.fixture(scope="session")
def sample_take_dir(tmp_path_factory):
    """The default sample take (10,000 vertices, 90 frames) on disk, with its true head motion."""
    import cv2

    from headtake.core.take import write_take
    from headtake.sample_scenes.sample_take import build_sample_take

    take, texture, truth = build_sample_take(texture_size=256)
    folder = tmp_path_factory.mktemp("sample_take")
    ok, png = cv2.imencode(".png", texture[..., ::-1])
    write_take(take, folder, texture_bytes=png.tobytes())
    return folder, take, truth


@pytest.fixture
def small_take(tmp_path):
    """A small sample take folder: 2,500 vertices, 6 frames."""
    from headtake.core.take import write_take
    from headtake.sample_scenes.sample_take import build_sample_take

    take, _texture, truth = build_sample_take(vertex_count=2500, frame_count=6, texture_size=32)
    folder = tmp_path / "small_take"
    write_take(take, folder)
    return folder, take


@pytest.fixture
def quad_take_folder(tmp_path):
    """A version 2 take folder (tests/quad_takes.py: quads, triangles, a hexagon), and its Take."""
    from quad_takes import quad_take

    from headtake.core.take import write_take

    take = quad_take()
    folder = tmp_path / "quad_take"
    write_take(take, folder)
    return folder, take
