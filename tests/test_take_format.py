"""The take format: round trips, per-frame mesh files, and a corpus of broken takes (no bpy)."""

from __future__ import annotations

import dataclasses
import hashlib
import json
import shutil

import numpy as np
import pytest
from broken_takes import CASES
from hypothesis import given, settings
from hypothesis import strategies as st
from take_fields import assert_same_take, with_every_field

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


# ----------------------------------------------------------------------------- every field survives


@pytest.fixture(scope="module")
def full_take(tmp_path_factory):
    """The small sample take with every field of Take set (tests/take_fields.py)."""
    import cv2

    from headtake.sample_scenes.sample_take import build_sample_take

    take, texture, _truth = build_sample_take(vertex_count=2500, frame_count=4, texture_size=16)
    png = cv2.imencode(".png", texture[..., ::-1])[1].tobytes()
    return with_every_field(take, tmp_path_factory.mktemp("full_source"), png)


def _write_take(take, out, tmp_path):
    write_take(take, out)


def _write_loaded_take(take, out, tmp_path):
    """A loaded take (memory-mapped vertices, its texture inside its own folder) written again."""
    write_take(take, tmp_path / "first")
    write_take(load_take(tmp_path / "first"), out)


TAKE_WRITERS = {"write_take": _write_take, "write_take of a loaded take": _write_loaded_take}


@pytest.mark.parametrize("writer", sorted(TAKE_WRITERS))
def test_every_field_of_a_take_survives_each_writer(full_take, tmp_path, writer):
    out = tmp_path / "out"
    TAKE_WRITERS[writer](full_take, out, tmp_path)
    assert_same_take(load_take(out), full_take, changed={"folder": out})


def test_the_field_comparison_sees_a_lost_or_changed_field(full_take, tmp_path):
    write_take(full_take, tmp_path / "out")
    back = load_take(tmp_path / "out")
    for field, value in (
        ("parts", None),
        ("rig", {"cameras": full_take.rig["cameras"][:1]}),
        ("extra", {}),
        ("texture", tmp_path / "out" / "take.json"),
        ("control_points", full_take.control_points[:-1]),
    ):
        lost = dataclasses.replace(back, **{field: value})
        with pytest.raises(AssertionError, match=field):
            assert_same_take(lost, full_take, changed={"folder": tmp_path / "out"})
    radius = dataclasses.replace(back, control_points=list(back.control_points))
    radius.control_points[3] = dataclasses.replace(radius.control_points[3], radius=0.5)
    with pytest.raises(AssertionError, match=r"control_points\[3\]\.radius"):
        assert_same_take(radius, full_take, changed={"folder": tmp_path / "out"})


# ----------------------------------------------------------------------------- index dtypes, nesting


def _tiny_take(tmp_path, faces, stable=None):
    verts = np.arange(2 * 5 * 3, dtype=np.float32).reshape(2, 5, 3) / 10
    take = Take("tiny", 24.0, verts, np.array([[0, 1, 2], [2, 3, 4]], np.int32), [])
    folder = tmp_path / "tiny"
    write_take(take, folder)
    np.save(folder / "faces.npy", faces)
    if stable is not None:
        np.save(folder / "stable_vertices.npy", stable)
        meta = json.loads((folder / "take.json").read_text())
        meta["stable_vertices"] = "stable_vertices.npy"
        (folder / "take.json").write_text(json.dumps(meta))
    return folder


@pytest.mark.parametrize("dtype", ["int8", "uint8", "int16", "uint16", "uint32", "int64", "uint64"])
def test_faces_of_any_integer_dtype_in_range_load_as_the_same_faces(tmp_path, dtype):
    folder = _tiny_take(tmp_path, np.array([[0, 1, 2], [2, 3, 4]], dtype), np.array([4, 0, 3], dtype))
    take = load_take(folder)
    assert take.faces.dtype == np.int32 and take.faces.tolist() == [[0, 1, 2], [2, 3, 4]]
    assert take.stable_vertices.dtype == np.int32 and take.stable_vertices.tolist() == [4, 0, 3]


@pytest.mark.parametrize(
    "dtype, index",
    [
        ("uint64", 2**64 - 1),  # int32: -1
        ("uint64", 2**63 + 1),  # int32: 1, and the face then repeats a vertex
        ("uint64", 2**32 + 3),  # int32: 3, a valid index: silently another face
        ("int64", 2**32 + 3),
        ("int64", -(2**32) + 3),
        ("uint32", 2**32 - 2),
        ("uint32", 5),
        ("int8", -1),
        ("uint8", 255),
    ],
)
def test_a_face_index_outside_the_vertices_is_named_before_any_cast(tmp_path, dtype, index):
    faces = np.array([[0, 1, 2], [2, 3, 4]], dtype)
    faces[1, 1] = np.array(index).astype(dtype)  # exact: every case fits its dtype
    folder = _tiny_take(tmp_path, faces)
    with pytest.raises(TakeError) as err:
        load_take(folder)
    message = str(err.value)
    assert str(folder / "faces.npy") in message
    assert f"face 1 [2, {index}, 4] has vertex index {index} outside 0..4" in message, message


@pytest.mark.parametrize("dtype, index", [("uint64", 2**63 + 2), ("int64", 2**32 + 2), ("uint32", 2**32 - 1)])
def test_a_stable_vertex_outside_the_vertices_is_named_before_any_cast(tmp_path, dtype, index):
    folder = _tiny_take(tmp_path, np.array([[0, 1, 2], [2, 3, 4]], np.int32), np.array([0, index, 3], dtype))
    with pytest.raises(TakeError, match=f"stable_vertices.npy: vertex index {index} outside 0..4"):
        load_take(folder)


def _nest(depth: int):
    value = 1
    for _ in range(depth):
        value = [value]
    return value


def test_take_json_nesting_is_limited_and_named(tmp_path):
    folder = _tiny_take(tmp_path, np.array([[0, 1, 2], [2, 3, 4]], np.int32))
    meta = json.loads((folder / "take.json").read_text())
    # The top-level object is one level: an extra key holding 31 nested lists reaches 32.
    (folder / "take.json").write_text(json.dumps({**meta, "deep": _nest(31)}))
    take = load_take(folder)
    write_take(take, tmp_path / "again")
    assert load_take(tmp_path / "again").extra == {"deep": _nest(31)}
    for depth in (32, 900, 100_000):  # 900 parses in Python; 100,000 overflows its recursion
        (folder / "take.json").write_text(
            json.dumps(meta)[:-1] + ', "deep": ' + "[" * depth + "]" * depth + "}"
        )
        with pytest.raises(TakeError, match="take.json: JSON nested more than 32 levels deep"):
            load_take(folder)


def test_a_deeply_nested_rig_json_is_named(tmp_path):
    from headtake.core.rig import load_rig

    path = tmp_path / "rig.json"
    path.write_text('{"format": "headtake.rig", "cameras": ' + "[" * 100_000 + "]" * 100_000 + "}")
    with pytest.raises(TakeError, match="rig.json: JSON nested more than 32 levels deep"):
        load_rig(path)
