"""OBJ target sets, MakeHuman targets and the posed-mesh writers."""

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from blendatten_core import InputError
from blendatten_core.io import load_model, write_obj, write_ply
from blendatten_core.io.obj import read_obj_mesh, read_obj_targets

NEUTRAL = """# a quad and a triangle, with the usual extras
mtllib face.mtl
o face
v 0 0 0
v 1 0 0
v 1 1 0
v 0 1 0
v 2 0 0
vt 0 0
vn 0 0 1
g skin
usemtl skin
s 1
f 1/1/1 2/1/1 3/1/1 4/1/1
f -4//1 5//1 -3//1
"""


def write_set(folder, shapes, *, names=None, delta=False):
    folder.mkdir(parents=True, exist_ok=True)
    names = names or [f"t{k}" for k in range(len(shapes))]
    for name, shape in zip(names, shapes, strict=True):
        lines = [f"v {float(x)!r} {float(y)!r} {float(z)!r}" for x, y, z in shape]
        (folder / f"{name}.obj").write_text("\n".join(lines) + "\nf 1 2 3\n")


def neutral_positions():
    return np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [2, 0, 0]], float)


@pytest.fixture
def rig(tmp_path):
    (tmp_path / "face.obj").write_text(NEUTRAL)
    base = neutral_positions()
    smile = base.copy()
    smile[1] += [0, 0.5, 0]
    blink = base.copy()
    blink[3] += [0, -0.25, 0.1]
    blink += 1e-9  # float noise from a whole-face export: dropped
    write_set(tmp_path / "targets", [smile, blink], names=["smile", "blink"])
    return tmp_path


def test_whole_face_targets_from_the_default_folder(rig):
    model = load_model(rig / "face.obj")
    assert model.names == ("blink", "smile")  # sorted by file name
    assert np.array_equal(model.neutral, neutral_positions())
    assert model.faces.tolist() == [[0, 1, 2], [0, 2, 3], [1, 4, 2]]
    d = model.dense_deltas()
    assert np.allclose(d[1, 1], [0, 0.5, 0]) and np.count_nonzero(d[1]) == 1
    assert np.allclose(d[0, 3], [0, -0.25, 0.1])
    assert model.deltas[:, 0].nnz == 2  # the 1e-9 noise is gone


def test_targets_by_glob_and_as_deltas(rig, tmp_path):
    only = read_obj_targets(rig / "face.obj", str(rig / "targets" / "sm*.obj"))
    assert only.names == ("smile",)
    deltas = np.zeros((5, 3))
    deltas[4] = [0.0, 0.0, 1.0]
    write_set(tmp_path / "d", [deltas], names=["push"])
    model = load_model(rig / "face.obj", targets=tmp_path / "d", delta=True)
    assert np.array_equal(model.dense_deltas()[0], deltas)


def test_makehuman_targets_on_a_base_obj(rig, tmp_path):
    folder = tmp_path / "units"
    folder.mkdir()
    (folder / "jawOpen.target").write_text("# MakeHuman target\n1 0 -.002 .001\n4 0.5 0 0\n")
    model = load_model(rig / "face.obj", targets=folder)
    assert model.names == ("jawOpen",)
    expected = np.zeros((5, 3))
    expected[1] = [0, -0.002, 0.001]
    expected[4] = [0.5, 0, 0]
    assert np.array_equal(model.dense_deltas()[0], expected)


@pytest.mark.parametrize(
    ("setup", "message"),
    [
        (
            lambda d: write_set(d / "targets", [np.zeros((4, 3))], names=["short"]),
            r"short\.obj: has 4 vertices, the neutral face\.obj has 5",
        ),
        (lambda d: (d / "targets").mkdir(), "no target files"),
        (lambda d: write_set(d / "targets", [np.full((5, 3), np.nan)]), "NaN or Inf"),
        (
            lambda d: (
                (d / "targets" / "x.target").write_text("99 1 1 1\n")
                if (d / "targets").mkdir() is None
                else None
            ),
            "outside the base mesh",
        ),
        (
            lambda d: (
                (d / "targets" / "x.target").write_text("1 1 one 1\n")
                if (d / "targets").mkdir() is None
                else None
            ),
            "expected lines 'vertex dx dy dz'",
        ),
        (lambda d: None, "no targets: give --targets"),
    ],
)
def test_bad_target_sets(tmp_path, setup, message):
    (tmp_path / "face.obj").write_text(NEUTRAL)
    setup(tmp_path)
    with pytest.raises(InputError, match=message):
        load_model(tmp_path / "face.obj")


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("", "no vertices"),
        ("v 0 0 0\nv 1 0 0\nf 1 2\n", "fewer than 3 vertices"),
        ("v 0 0 0\nv 1 0 0\nv 1 1 0\nf 1 2 9\n", r"face 1 uses a vertex outside 1\.\.3"),
        ("v 0 0 x\n", "not a number"),
        ("v 0 0 0\nv 1 0 0\nv 1 1 0\nf 1 2 a\n", "not an integer"),
    ],
)
def test_bad_obj_files(tmp_path, text, message):
    (tmp_path / "m.obj").write_text(text)
    with pytest.raises(InputError, match=message):
        read_obj_mesh(tmp_path / "m.obj")


@given(st.text(alphabet="vf0123456789 ./-#\nxyzn", max_size=200))
def test_fuzzed_obj_text_fails_cleanly(tmp_path_factory, text):
    path = tmp_path_factory.mktemp("obj") / "m.obj"
    path.write_text(text)
    try:
        vertices, faces = read_obj_mesh(path)
    except InputError:
        return
    assert vertices.ndim == 2 and (faces.size == 0 or faces.max() < len(vertices))


def test_posed_writers_round_trip(rig, tmp_path):
    model = load_model(rig / "face.obj")
    posed = model.blend([0.5, 1.0])
    write_obj(tmp_path / "p.obj", posed, model.faces)
    vertices, faces = read_obj_mesh(tmp_path / "p.obj")
    assert np.array_equal(vertices.astype(np.float32), posed.astype(np.float32))  # float32 exact
    assert np.array_equal(faces, model.faces)
    write_ply(tmp_path / "p.ply", posed, model.faces)
    data = (tmp_path / "p.ply").read_bytes()
    header, body = data.split(b"end_header\n", 1)
    assert b"element vertex 5" in header and b"element face 3" in header
    assert np.array_equal(
        np.frombuffer(body[: 5 * 12], "<f4").reshape(5, 3), posed.astype(np.float32)
    )
    records = np.frombuffer(body[5 * 12 :], dtype=[("n", "u1"), ("v", "<i4", (3,))])
    assert (records["n"] == 3).all() and np.array_equal(records["v"], model.faces)


def test_progress_is_reported(rig):
    calls = []
    load_model(rig / "face.obj", progress=lambda done, total: calls.append((done, total)))
    assert calls[0] == (0, 2) and calls[-1] == (2, 2)


def test_negative_indices_count_back_from_the_face(tmp_path):
    (tmp_path / "m.obj").write_text(
        "v 0 0 0\nv 1 0 0\nv 0 1 0\nf -3 -2 -1\nv 2 0 0\nv 3 0 0\nv 2 1 0\nf -3 -2 -1\n"
    )
    _, faces = read_obj_mesh(tmp_path / "m.obj")
    assert faces.tolist() == [[0, 1, 2], [3, 4, 5]]


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("v 0 0 0\nv 1 0\nv 1 1 0\nf 1 2 3\n", "fewer than 3 coordinates"),
        ("v 0 0 0\nv 1 0 0\nv 1 1 0\nf 1 2 99999999999999999999\n", "far too large"),
    ],
)
def test_malformed_obj_lines_are_named(tmp_path, text, message):
    (tmp_path / "m.obj").write_text(text)
    with pytest.raises(InputError, match=message):
        read_obj_mesh(tmp_path / "m.obj")


def test_written_files_get_the_usual_permissions(tmp_path):
    import os

    umask = os.umask(0o022)
    try:
        write_obj(tmp_path / "a.obj", np.zeros((3, 3)), np.array([[0, 1, 2]]))
        assert (tmp_path / "a.obj").stat().st_mode & 0o777 == 0o644
        (tmp_path / "a.obj").chmod(0o600)  # replacing a file keeps its mode
        write_obj(tmp_path / "a.obj", np.zeros((3, 3)), None)
        assert (tmp_path / "a.obj").stat().st_mode & 0o777 == 0o600
    finally:
        os.umask(umask)
