"""The take format: round trips, per-frame mesh files, and a corpus of broken takes (no bpy)."""

from __future__ import annotations

import hashlib
import shutil

import numpy as np
import pytest
from broken_takes import CASES
from hypothesis import given, settings
from hypothesis import strategies as st

from headtake.core.errors import TakeError
from headtake.core.take import ControlPoint, Take, load_take, write_take


def folder_digest(folder):
    return {
        p.relative_to(folder).as_posix(): hashlib.sha256(p.read_bytes()).hexdigest()
        for p in sorted(folder.rglob("*"))
        if p.is_file()
    }


def test_write_then_read_gives_identical_arrays(small_take):
    folder, take = small_take
    loaded = load_take(folder)
    assert np.array_equal(np.asarray(loaded.vertices), take.vertices)
    assert loaded.vertices.dtype == np.float32
    assert np.array_equal(loaded.faces, take.faces)
    assert np.array_equal(loaded.uvs, take.uvs)
    assert np.array_equal(loaded.stable_vertices, take.stable_vertices)
    assert loaded.control_points == take.control_points
    assert loaded.fps == take.fps and loaded.name == take.name


@settings(max_examples=25, deadline=None)
@given(
    frames=st.integers(1, 5),
    verts=st.integers(3, 40),
    fps=st.floats(1.0, 240.0),
    seed=st.integers(0, 2**31 - 1),
    free=st.integers(0, 3),
)
def test_round_trip_of_any_valid_take(tmp_path_factory, frames, verts, fps, seed, free):
    rng = np.random.default_rng(seed)
    faces = np.array([rng.permutation(verts)[:3] for _ in range(max(1, verts // 2))], np.int32)
    cps = [
        ControlPoint(f"p{k}", "other", int(k), float(rng.uniform(0.001, 0.1))) for k in range(min(3, verts))
    ]
    cps += [ControlPoint(f"free{k}", "nose", None, 0.01) for k in range(free)]
    take = Take(
        name="t",
        fps=fps,
        vertices=rng.normal(size=(frames, verts, 3)).astype(np.float32),
        faces=faces,
        control_points=cps,
        uvs=rng.random((len(faces), 3, 2)).astype(np.float32),
        free_control_points=rng.normal(size=(frames, free, 3)).astype(np.float32) if free else None,
    )
    folder = tmp_path_factory.mktemp("take")
    write_take(take, folder)
    back = load_take(folder / "take.json")
    assert np.array_equal(np.asarray(back.vertices), take.vertices)
    assert np.array_equal(back.faces, take.faces) and np.array_equal(back.uvs, take.uvs)
    assert back.control_points == take.control_points
    assert np.array_equal(back.control_point_positions(), take.control_point_positions())


def test_per_frame_obj_files_load_like_the_npy(small_take, tmp_path):
    folder, take = small_take
    copy = tmp_path / "objs"
    shutil.copytree(folder, copy)
    CASES["frame_file_missing"][0](copy)  # writes OBJs, leaving frame 3 out
    v = np.load(folder / "vertices.npy")
    lines = [f"v {x:.9g} {y:.9g} {z:.9g}" for x, y, z in v[3]] + [
        f"f {a + 1} {b + 1} {c + 1}" for a, b, c in take.faces
    ]
    (copy / "frames" / "0003.obj").write_text("\n".join(lines) + "\n")
    loaded = load_take(copy)
    assert np.allclose(loaded.vertices, take.vertices, atol=1e-7)


@pytest.mark.parametrize("case", sorted(CASES))
def test_broken_take_gets_its_own_clear_error(small_take, tmp_path, case):
    folder, _take = small_take
    broken = tmp_path / "broken"
    shutil.copytree(folder, broken)
    breaker, fragments = CASES[case]
    breaker(broken)
    before = folder_digest(broken)
    with pytest.raises(TakeError) as err:
        load_take(broken)
    message = str(err.value)
    for fragment in fragments:
        assert fragment in message, f"{case}: {fragment!r} not in {message!r}"
    assert folder_digest(broken) == before, "loading must not touch the files"


def test_broken_takes_give_distinct_messages(small_take, tmp_path):
    folder, _take = small_take
    messages = {}
    for case, (breaker, _fragments) in CASES.items():
        broken = tmp_path / case
        shutil.copytree(folder, broken)
        breaker(broken)
        with pytest.raises(TakeError) as err:
            load_take(broken)
        messages[case] = str(err.value).replace(str(broken), "<take>")
    assert len(CASES) >= 10
    assert len(set(messages.values())) == len(messages), messages
