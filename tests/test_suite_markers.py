"""The suite's own markers: the fast core selection never touches Blender, and the slow list names
tests that exist (so it cannot rot into a list that marks nothing)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import conftest

ROOT = Path(__file__).resolve().parent.parent


def collected(*args: str) -> set[str]:
    out = subprocess.run(
        [sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", "--collect-only", *args, "tests"],
        cwd=ROOT,
        capture_output=True,
        text=True,
        check=True,
    ).stdout
    return {line.strip() for line in out.splitlines() if "::" in line}


def test_not_blender_selects_only_core_tests_and_not_slow_drops_the_slow_ones():
    everything = collected()
    core = collected("-m", "not blender")
    fast = collected("-m", "not slow")
    assert core and core < everything
    assert not any("test_blender_" in t or t.startswith("tests/test_extension.py") for t in core)
    assert all(t in core for t in everything if t.startswith("tests/test_take_format.py"))
    assert fast < everything
    names = {t.split("::")[1].split("[")[0] for t in everything}
    modules = {t.split("::")[0].removeprefix("tests/").removesuffix(".py") for t in everything}
    assert names >= conftest.SLOW_TESTS, conftest.SLOW_TESTS - names
    assert modules >= conftest.SLOW_MODULES, conftest.SLOW_MODULES - modules
    assert not any(t.split("::")[1].split("[")[0] in conftest.SLOW_TESTS for t in fast)


def test_the_fast_core_tests_run_without_importing_bpy():
    code = (
        "import sys, pytest\n"
        "rc = pytest.main(['-q', '-p', 'no:cacheprovider', '-m', 'not blender and not slow', "
        "'tests/test_take_format.py', 'tests/test_pose.py'])\n"
        "assert 'bpy' not in sys.modules, 'bpy was imported'\n"
        "sys.exit(rc)\n"
    )
    subprocess.run([sys.executable, "-c", code], cwd=ROOT, check=True, capture_output=True)
