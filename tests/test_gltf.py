"""glTF/GLB morph targets: the Khronos samples, every accessor feature, round trips, bad files."""

import copy
import json
import random
import re
import shutil
import struct
from collections import Counter
from pathlib import Path

import numpy as np
import pytest
from gltf_builder import Builder, quad
from hypothesis import given
from hypothesis import strategies as st
from reference import random_model

from blendatten_core import BlendshapeModel, InputError
from blendatten_core.io import glb_bytes, load_model, read_gltf, write_glb
from blendatten_core.model import MeshPart
from blendatten_core.resources import default_face_path

SAMPLES = Path(__file__).resolve().parents[2] / "shared" / "models" / "gltf-morph-samples"
needs_samples = pytest.mark.skipif(not SAMPLES.is_dir(), reason=f"{SAMPLES} is absent")


def raw_accessor(document, binary_by_buffer, index):
    """Tightly packed float32 accessor data, decoded the plain way (samples only)."""
    accessor = document["accessors"][index]
    view = document["bufferViews"][accessor["bufferView"]]
    data = binary_by_buffer[view["buffer"]]
    start = view.get("byteOffset", 0) + accessor.get("byteOffset", 0)
    width = {"VEC3": 3, "VEC4": 4}[accessor["type"]]
    stride = view.get("byteStride", 4 * width)
    rows = [np.frombuffer(data, "<f4", width, start + i * stride) for i in range(accessor["count"])]
    return np.array(rows, dtype=np.float64)


@needs_samples
@pytest.mark.parametrize(
    ("sample", "names", "scale"),
    [
        ("AnimatedMorphCube", ["target_0", "target_1"], 100.0),
        ("AnimatedMorphSphere", ["target_0", "target_1"], 100.0),
        ("MorphPrimitivesTest", ["target_0"], 1.0),
        ("MorphStressTest", [f"Key {k}" for k in range(1, 9)], 1.0),
        ("SimpleMorph", ["target_0", "target_1"], 1.0),
    ],
)
def test_khronos_samples(sample, names, scale):
    path = SAMPLES / sample / "glTF" / f"{sample}.gltf"
    document = json.loads(path.read_text())
    buffers = [(path.parent / b["uri"]).read_bytes() for b in document["buffers"]]
    model = read_gltf(path)
    assert list(model.names) == names
    primitives = [p for mesh in document["meshes"] for p in mesh["primitives"]]
    counts = [document["accessors"][p["attributes"]["POSITION"]]["count"] for p in primitives]
    assert model.n_vertices == sum(counts)
    triangles = sum(document["accessors"][p["indices"]]["count"] // 3 for p in primitives)
    assert len(model.faces) == triangles
    deltas = model.dense_deltas()
    start = 0
    for primitive, count in zip(primitives, counts, strict=True):
        for k, target in enumerate(primitive.get("targets", [])):
            expected = raw_accessor(document, buffers, target["POSITION"])
            ours = deltas[k, start : start + count]
            # The node transform is a rotation and a uniform scale: lengths scale by it.
            assert np.allclose(
                np.linalg.norm(ours, axis=1),
                scale * np.linalg.norm(expected, axis=1),
                atol=1e-5 * scale,
            )
        start += count
    assert np.array_equal(
        model.default_weights, document["meshes"][0].get("weights", [0.0] * len(names))
    )


def test_interleaved_sparse_and_named_targets(tmp_path):
    b = Builder()
    positions, indices = quad()
    normals = np.tile([0.0, 0.0, 1.0], (4, 1))
    position, normal = b.interleaved(positions, normals)
    smile = b.sparse(4, rows=[1, 3], values=[[0.0, 0.5, 0.0], [0.25, 0.0, 0.0]])
    frown = b.accessor(np.tile([0.0, -0.1, 0.0], (4, 1)))
    prim = {"attributes": {"POSITION": position, "NORMAL": normal},
            "indices": b.accessor(indices, "<u2", minmax=False), "targets": [{"POSITION": smile}, {"POSITION": frown}]}  # fmt: skip
    b.node(mesh=b.mesh([prim], names=["smile", "frown"], weights=[0.25, 0.0]))
    model = read_gltf(b.write_gltf(tmp_path / "face.gltf"))
    assert model.names == ("smile", "frown")
    assert np.array_equal(model.neutral, positions)
    assert np.array_equal(model.normals, normals)
    expected = np.zeros((4, 3))
    expected[1] = [0.0, 0.5, 0.0]
    expected[3] = [0.25, 0.0, 0.0]
    assert np.array_equal(model.dense_deltas()[0], expected)
    assert np.allclose(model.dense_deltas()[1], [[0.0, -0.1, 0.0]] * 4)
    assert model.faces.tolist() == [[0, 1, 2], [0, 2, 3]]
    assert model.default_weights.tolist() == [0.25, 0.0]
    assert model.normal_deltas is None  # no NORMAL targets: normals are recomputed per pose


@pytest.mark.parametrize(
    ("dtype", "divisor"), [("<i1", 127.0), ("<u1", 255.0), ("<i2", 32767.0), ("<u2", 65535.0)]
)
def test_normalized_quantized_accessors(tmp_path, dtype, divisor):
    """KHR_mesh_quantization: integer positions and targets, normalized to [-1, 1] or [0, 1]."""
    b = Builder()
    b.doc["extensionsUsed"] = b.doc["extensionsRequired"] = ["KHR_mesh_quantization"]
    info = np.iinfo(np.dtype(dtype))
    raw = np.array([[info.max, 0, 0], [0, info.max // 2, 0], [0, 0, 1]])
    delta_raw = np.array([[0, 0, 1], [0, 0, 0], [info.max // 4, 0, 0]])
    if info.min < 0:
        raw[2, 2] = info.min  # -128 / 127 clamps to -1
    prim = {"attributes": {"POSITION": b.accessor(raw, dtype, normalized=True)},
            "targets": [{"POSITION": b.accessor(delta_raw, dtype, normalized=True)}]}  # fmt: skip
    b.node(mesh=b.mesh([prim]))
    model = read_gltf(b.write_gltf(tmp_path / "q.gltf", embed=True))
    expected = np.maximum(raw / divisor, -1.0)
    assert np.allclose(model.neutral, expected, rtol=0, atol=1e-15)
    assert np.allclose(model.dense_deltas()[0], delta_raw / divisor, rtol=0, atol=1e-15)
    assert model.faces.tolist() == [[0, 1, 2]]  # no indices: consecutive vertices


def test_unnormalized_integer_positions_with_a_dequantizing_node(tmp_path):
    b = Builder()
    raw = np.array([[0, 0, 0], [1000, 0, 0], [0, 1000, 0]])
    prim = {"attributes": {"POSITION": b.accessor(raw, "<u2")},
            "targets": [{"POSITION": b.accessor([[0, 0, 500], [0, 0, 0], [0, 0, 0]], "<i2")}]}  # fmt: skip
    b.node(mesh=b.mesh([prim], names=["t"]), scale=[0.001, 0.001, 0.001])
    model = read_gltf(b.write_gltf(tmp_path / "q.gltf"))
    assert np.allclose(model.neutral, raw * 0.001)
    assert np.allclose(model.dense_deltas()[0, 0], [0, 0, 0.5])


def test_several_meshes_combine_by_name_with_transforms_and_static_geometry(tmp_path):
    b = Builder()
    head, indices = quad()

    def prim(positions, targets):
        return {"attributes": {"POSITION": b.accessor(positions)}, "indices": b.accessor(indices, "<u2", minmax=False),
                "targets": [{"POSITION": b.accessor(t)} for t in targets]}  # fmt: skip

    up = np.tile([0.0, 1.0, 0.0], (4, 1))
    side = np.tile([1.0, 0.0, 0.0], (4, 1))
    head_mesh = b.mesh([prim(head, [up, side])], names=["jawOpen", "blink"], name="head")
    teeth_mesh = b.mesh([prim(head, [side])], names=["jawOpen"], weights=[0.5], name="teeth")
    hair_mesh = b.mesh([{"attributes": {"POSITION": b.accessor(head)}, "mode": 0}], name="hair")
    # A parent rotating 90 degrees about z and translating; its child the teeth, mirrored in x.
    b.node(mesh=head_mesh)
    child = b.node(
        root=False, mesh=teeth_mesh, matrix=[-1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1]
    )
    s = np.sqrt(0.5)
    b.node(children=[child], rotation=[0.0, 0.0, s, s], translation=[0.0, 0.0, 5.0])
    b.node(mesh=hair_mesh, translation=[0.0, 10.0, 0.0])
    b.node(mesh=head_mesh, scale=[2.0, 2.0, 2.0])  # the same mesh instanced twice
    model = read_gltf(b.write_gltf(tmp_path / "rig.gltf"))
    assert model.names == ("jawOpen", "blink")
    assert [p.name for p in model.parts] == ["head", "teeth", "hair", "head"]
    assert model.n_vertices == 16 and len(model.faces) == 6  # hair: points, no triangles
    d = model.dense_deltas()
    assert np.allclose(d[0, 0:4], up) and np.allclose(d[1, 0:4], side)
    # teeth: x mirrored, then rotated 90 degrees about z: +x -> -x -> -y
    assert np.allclose(d[0, 4:8], [[0.0, -1.0, 0.0]] * 4) and np.allclose(d[1, 4:8], 0.0)
    assert np.allclose(model.neutral[5], [0.0, -1.0, 5.0])  # (1,0,0) -> (-1,0,0) -> (0,-1,0) + t
    # the mirroring flips triangle winding back to counter-clockwise
    assert model.faces[2].tolist() == [6, 5, 4]
    assert np.allclose(d[:, 8:12], 0.0)  # static geometry: zero delta
    assert np.allclose(model.neutral[8:12], head + np.array([0.0, 10.0, 0.0]))
    assert np.allclose(d[0, 12:16], 2 * up)  # deltas by the linear part
    assert model.default_weights.tolist() == [0.5, 0.0]


def test_triangle_strips_and_fans(tmp_path):
    b = Builder()
    positions = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0], [0, 2, 0]], float)
    for mode in (5, 6):
        prim = {"attributes": {"POSITION": b.accessor(positions)}, "mode": mode,
                "targets": [{"POSITION": b.accessor(np.ones((5, 3)))}]}  # fmt: skip
        b.node(mesh=b.mesh([prim]))
    model = read_gltf(b.write_gltf(tmp_path / "modes.gltf"))
    assert model.faces[:3].tolist() == [[0, 1, 2], [2, 1, 3], [2, 3, 4]]
    assert model.faces[3:].tolist() == [[5, 6, 7], [5, 7, 8], [5, 8, 9]]


def test_glb_round_trip_is_exact_in_float32(tmp_path, rng):
    neutral = rng.normal(size=(30, 3))
    deltas = rng.normal(size=(4, 30, 3))
    deltas[:, 10:] = 0.0
    deltas[2] = 0.0  # an empty target is kept by name
    faces = np.array([[i, i + 1, i + 2] for i in range(0, 27, 3)])
    parts = [MeshPart("a", 0, 12, 0, 4), MeshPart("b", 12, 30, 4, 9)]
    model = BlendshapeModel(neutral, deltas, ["w", "x", "y", "z"], faces=faces, parts=parts,
                            ranges={"x": (-1.0, 2.0)}, default_weights=[0.0, 0.5, 0, 0])  # fmt: skip
    write_glb(tmp_path / "m.glb", model)
    back = read_gltf(tmp_path / "m.glb")
    assert np.array_equal(back.neutral, neutral.astype(np.float32))
    assert np.array_equal(back.dense_deltas(), deltas.astype(np.float32))
    assert back.names == model.names  # the empty target too, in order
    assert np.array_equal(back.faces, faces)
    assert [p.name for p in back.parts] == ["a", "b"]
    assert back.ranges[back.names.index("x")].tolist() == [-1.0, 2.0]
    assert back.default_weights[back.names.index("x")] == 0.5
    # A second round trip changes nothing at all.
    write_glb(tmp_path / "n.glb", back)
    again = read_gltf(tmp_path / "n.glb")
    assert again.names == back.names and (again.deltas != back.deltas).nnz == 0
    assert np.array_equal(again.neutral, back.neutral)


def test_writer_uses_sparse_accessors_where_smaller(rng):
    model = random_model(rng, n=200, m=2)
    local = model.dense_deltas()
    local[0, 5:] = 0.0  # target 0 moves 5 vertices: sparse; target 1 moves all: dense
    data = glb_bytes(BlendshapeModel(model.neutral, local, model.names, faces=model.faces))
    (length,) = struct.unpack_from("<I", data, 12)
    document = json.loads(data[20 : 20 + length])
    targets = document["meshes"][0]["primitives"][0]["targets"]
    accessors = [document["accessors"][t["POSITION"]] for t in targets]
    assert "sparse" in accessors[0] and accessors[0]["sparse"]["count"] == 5
    assert "sparse" not in accessors[1]


@needs_samples
@pytest.mark.parametrize(
    "sample", ["AnimatedMorphCube", "MorphPrimitivesTest", "MorphStressTest", "SimpleMorph"]
)
def test_samples_round_trip(tmp_path, sample):
    from blendatten_core.io.gltf import rebuilt_glb_bytes

    model = read_gltf(SAMPLES / sample / "glTF" / f"{sample}.gltf")
    # Written from a copy of its own document: read back, it is the same model, exactly.
    write_glb(tmp_path / "s.glb", model)
    back = read_gltf(tmp_path / "s.glb")
    assert back.names == model.names
    assert np.array_equal(back.neutral, model.neutral)
    assert np.array_equal(back.dense_deltas(), model.dense_deltas())
    assert np.array_equal(back.faces, model.faces)
    # Rebuilt by blendatten's own writer (what OBJ and NPZ sources get): exact in float32.
    (tmp_path / "r.glb").write_bytes(rebuilt_glb_bytes(model))
    back = read_gltf(tmp_path / "r.glb")
    assert back.names == model.names
    assert np.array_equal(back.neutral, model.neutral.astype(np.float32))
    assert np.array_equal(back.dense_deltas(), model.dense_deltas().astype(np.float32))
    assert np.array_equal(back.faces, model.faces)


def test_default_face_asset():
    path = default_face_path()
    assert path.suffix == ".glb" and path.stat().st_size < 3_000_000
    model = load_model(path)
    assert [p.name for p in model.parts] == [
        "head",
        "eye_left",
        "eye_right",
        "teeth_upper",
        "teeth_lower",
        "tongue",
    ]
    low, high = model.neutral.min(axis=0), model.neutral.max(axis=0)
    nose = model.neutral[np.argmax(model.neutral[:, 2])]
    assert abs(nose[0]) < 1e-3 and high[2] > 0  # facing +z, on the symmetry plane
    assert 1.3 < low[1] < high[1] < 1.8  # metres, standing height


# -- bad files ---------------------------------------------------------------------------------

#: The text of a Python exception (its type's name, or how Python words one): a reader's message
#: is its own, so that it never carries any of these.
PYTHON_ERROR = re.compile(
    r"\w*Error\b|\w*Exception\b|unhashable|object is not|NoneType|has no attribute|"
    r"not supported between|indices must be integers or slices|unsupported operand|"
    r"can only concatenate|invalid literal|could not convert|int too large|Exceeds the limit|"
    r"division by zero|could not be broadcast|cannot reshape|object of type|argument must be|"
    r"list index out of range|mismatch in its core dimension|buffer is too small"
)


def assert_own_message(error: InputError) -> None:
    """The message is one line of the reader's own, not a Python exception's text."""
    found = PYTHON_ERROR.search(error.problem)
    assert found is None, f"{found.group()!r} in the message: {error}"
    assert "\n" not in str(error), str(error)


def test_python_exception_texts_are_recognised():
    """The check above can fail: the issue's message, and others Python words, are caught."""
    for problem in [
        "malformed glTF (TypeError: unhashable type: 'dict')",
        "malformed glTF (KeyError: 'buffer')",
        "'NoneType' object is not subscriptable",
        "could not convert string to float: ''",
        "object of type 'int' has no len()",
        "list indices must be integers or slices, not str",
    ]:
        with pytest.raises(AssertionError):
            assert_own_message(InputError("f.gltf", problem))
    assert_own_message(InputError("f.gltf", "meshes[0].primitives[0].indices must be an integer"))


def valid_glb(rng) -> bytes:
    return glb_bytes(random_model(rng, n=12, m=2, faces=True))


def corrupt(tmp_path, name, data):
    path = tmp_path / name
    path.write_bytes(data)
    return path


@pytest.mark.parametrize(
    ("make", "message"),
    [
        (lambda g, t: corrupt(t, "e.glb", b""), "empty file"),
        (lambda g, t: corrupt(t, "t.glb", g[: len(g) // 2]), "truncated GLB"),
        (lambda g, t: corrupt(t, "h.glb", g[:14]), "truncated GLB header"),
        (lambda g, t: corrupt(t, "v.glb", g[:4] + struct.pack("<I", 1) + g[8:]), "GLB version 1"),
        (lambda g, t: corrupt(t, "j.gltf", b"{not json"), "not a glTF file"),
        (lambda g, t: corrupt(t, "x.gltf", b'{"asset": {"version": "1.0"}}'), "only glTF 2.0"),
        (lambda g, t: corrupt(t, "n.gltf", b'{"asset": {"version": "2.0"}}'), "no mesh"),
    ],
)
def test_corrupt_containers(tmp_path, rng, make, message):
    with pytest.raises(InputError, match=message) as error:
        read_gltf(make(valid_glb(rng), tmp_path))
    assert error.value.source.startswith(str(tmp_path))


def document_with(tmp_path, change, *, bin_too=True):
    b = Builder()
    positions, indices = quad()
    prim = {"attributes": {"POSITION": b.accessor(positions)}, "indices": b.accessor(indices, "<u2", minmax=False),
            "targets": [{"POSITION": b.accessor(np.ones((4, 3)))}]}  # fmt: skip
    b.node(mesh=b.mesh([prim], names=["t"]))
    path = b.write_gltf(tmp_path / "doc.gltf")
    document = json.loads(path.read_text())
    change(document)
    path.write_text(json.dumps(document))
    if not bin_too:
        path.with_suffix(".bin").unlink()
    return path


@pytest.mark.parametrize(
    ("change", "message"),
    [
        (
            lambda d: d.update(extensionsRequired=["KHR_draco_mesh_compression"]),
            "KHR_draco_mesh_compression.*gltf-transform",
        ),
        (
            lambda d: d.update(extensionsRequired=["EXT_meshopt_compression"]),
            "EXT_meshopt_compression.*gltfpack",
        ),
        (
            lambda d: d.update(extensionsRequired=["EXT_future_thing"]),
            "unsupported extension EXT_future_thing",
        ),
        (lambda d: d["meshes"][0]["primitives"][0].pop("targets"), "no morph targets"),
        (lambda d: d["accessors"][0].update(count=400), "runs past the end"),
        (lambda d: d["accessors"][0].update(componentType=999), "unknown componentType"),
        (
            lambda d: d["meshes"][0]["primitives"][0].update(indices=77),
            "accessors index 77 is out of range",
        ),
        (
            lambda d: d["nodes"][0].update(children=[0]),
            "reached twice: the node hierarchy is not a tree",
        ),
        (lambda d: d["nodes"][0].update(rotation=[0, 0, 0, 0]), "zero quaternion"),
        (lambda d: d["buffers"][0].update(byteLength=10**6), "truncated"),
        (lambda d: d["meshes"][0]["primitives"][0]["attributes"].pop("POSITION"), "no POSITION"),
    ],
)
def test_bad_documents(tmp_path, change, message):
    with pytest.raises(InputError, match=message):
        read_gltf(document_with(tmp_path, change))


def primitive(document):
    return document["meshes"][0]["primitives"][0]


def overflowing_transforms(document):
    """A parent and its child each scale by 1e300: finite each, infinite together."""
    document["nodes"][0]["scale"] = [1e300] * 3
    document["nodes"].append({"children": [0], "scale": [1e300] * 3})
    document["scenes"][0]["nodes"] = [1]


@pytest.mark.parametrize(
    ("change", "message"),
    [
        # The case: a dict where a code or an index is expected (unhashable).
        (
            lambda d: d["accessors"][0].update(componentType={}),
            r"\(accessors\[0\]\): unknown componentType \{\}",
        ),
        (lambda d: d["accessors"][2].update(type={"a": 1}), r"unknown type \{'a': 1\}"),
        (
            lambda d: d["nodes"][0].update(mesh={}),
            r"^\S+: nodes\[0\]\.mesh must be an integer >= 0, got \{\}$",
        ),
        (lambda d: d.update(scene={}), r"scene must be an integer >= 0, got \{\}"),
        (
            lambda d: d["scenes"][0].update(nodes=[[0]]),
            r"scenes\[0\]\.nodes\[0\] must be an integer",
        ),
        (lambda d: d.update(extensionsRequired=[{}]), r"extensionsRequired\[0\] must be a string"),
        (
            lambda d: primitive(d).update(mode={}),
            r"meshes\[0\]\.primitives\[0\]\.mode must be an integer from 0 to 6, got \{\}",
        ),
        (lambda d: primitive(d).update(mode=9), r"\.mode must be an integer from 0 to 6, got 9"),
        (
            lambda d: primitive(d).update(targets=[5]),
            r"meshes\[0\]\.primitives\[0\]\.targets\[0\] must be an object",
        ),
        (
            lambda d: primitive(d).update(targets=3),
            r"meshes\[0\]\.primitives\[0\]\.targets must be a list",
        ),
        (
            lambda d: primitive(d).update(indices={}),
            r"meshes\[0\]\.primitives\[0\]\.indices must be an integer >= 0, got \{\}",
        ),
        (
            lambda d: primitive(d)["targets"][0].update(POSITION=[2]),
            r"targets\[0\]\.POSITION must be an integer >= 0, got \[2\]",
        ),
        (
            lambda d: d["nodes"][0].update(children=[{}]),
            r"nodes\[0\]\.children\[0\] must be an integer",
        ),
        (
            lambda d: d["nodes"][0].update(children=[5]),
            r"nodes\[0\]\.children\[0\]: nodes index 5 is out of range \(1 nodes\)",
        ),
        (
            lambda d: d["nodes"][0].update(translation=[10**400, 0, 0]),
            r"nodes\[0\]\.translation must be 3 finite numbers",
        ),
        (overflowing_transforms, r"meshes\[0\] is placed by a node transform that is not finite"),
        (lambda d: d["meshes"][0].update(name=7), r"meshes\[0\]\.name must be a string, got 7"),
        (
            lambda d: d["accessors"][0].update(normalized="yes"),
            r"\(accessors\[0\]\)\.normalized must be true or false",
        ),
        (
            lambda d: d["accessors"][0].update(bufferView=[0]),
            r"\(accessors\[0\]\)\.bufferView must be an integer",
        ),
        (
            lambda d: d["bufferViews"][0].update(buffer={}),
            r"bufferViews\[0\]\.buffer must be an integer",
        ),
        (
            lambda d: primitive(d).update(indices=json.loads("[" * 500 + "]" * 500)),
            r"indices must be an integer >= 0, got \[\[\[\[\.\.\.\]\]\]\]$",
        ),
        (lambda d: d["buffers"][0].update(uri="http://[::1"), "is not a valid URI"),
        # Path.exists() raised OSError here, out of the reader.
        (
            lambda d: d["buffers"][0].update(uri="a" * 300 + ".bin"),
            "cannot read: File name too long",
        ),
        (
            lambda d: d["accessors"][2].update(
                sparse={
                    "count": 1,
                    "indices": {"bufferView": {}, "componentType": 5123},
                    "values": {"bufferView": 0},
                }
            ),
            r"\(accessors\[2\]\)\.sparse\.indices\.bufferView must be an integer",
        ),
        (
            lambda d: d["accessors"][2].update(
                sparse={"count": 1, "indices": {"bufferView": 1, "componentType": {}}, "values": {}}
            ),
            "sparse indices must be unsigned integers",
        ),
        (
            lambda d: d.update(extras={"targetRanges": {"t": [{}, 1]}}),
            r"extras\.targetRanges\['t'\] must be two finite numbers",
        ),
        (
            lambda d: d["meshes"][0].update(extras={"targetNames": ["t" * 2000]}),
            "2000 characters, beyond the limit of 1024",
        ),
        (lambda d: d.update(asset={"version": ["2.0"]}), r"asset\.version must be a string"),
    ],
)
def test_bad_values_are_named_by_their_json_path(tmp_path, change, message):
    """Each value the reader uses is checked where it is used: one line naming its JSON path."""
    with pytest.raises(InputError, match=message) as error:
        read_gltf(document_with(tmp_path, change))
    assert_own_message(error.value)


@pytest.mark.parametrize(
    "change",
    [
        lambda d: d["meshes"][0].update(weights=[{}]),  # default weights that are not numbers
        lambda d: d["nodes"][0].update(weights=[True]),
        lambda d: d["meshes"][0].update(extras=[1]),  # extras of any type are allowed
        lambda d: d.update(extras="x"),
        lambda d: d.update(extras={"targetRanges": {"t": "x", "other": [0, {}]}}),
    ],
)
def test_values_that_do_not_matter_are_ignored(tmp_path, change):
    model = read_gltf(document_with(tmp_path, change))
    assert model.n_targets == 1 and model.default_weights.tolist() == [0.0]


def test_signed_indices_that_are_negative_are_refused(tmp_path):
    b = Builder()
    positions, indices = quad()
    prim = {"attributes": {"POSITION": b.accessor(positions)}, "indices": b.accessor(indices - 1, "<i1", minmax=False),
            "targets": [{"POSITION": b.accessor(np.ones((4, 3)))}]}  # fmt: skip
    b.node(mesh=b.mesh([prim]))
    with pytest.raises(InputError, match=r"meshes\[0\]\.primitives\[0\]: an index is negative"):
        read_gltf(b.write_gltf(tmp_path / "signed.gltf"))


def test_missing_bin_names_it(tmp_path):
    with pytest.raises(InputError, match=r"missing buffer file doc\.bin"):
        read_gltf(document_with(tmp_path, lambda d: None, bin_too=False))


def test_nan_in_an_accessor(tmp_path):
    b = Builder()
    positions = np.array([[0, 0, 0], [1, 0, 0], [np.nan, 1, 0]])
    prim = {
        "attributes": {"POSITION": b.accessor(positions, minmax=False)},
        "targets": [{"POSITION": b.accessor(np.ones((3, 3)))}],
    }
    b.node(mesh=b.mesh([prim]))
    with pytest.raises(InputError, match="NaN or Inf"):
        read_gltf(b.write_gltf(tmp_path / "nan.gltf"))


@given(st.data())
def test_fuzzed_glb_bytes_fail_cleanly(tmp_path_factory, data):
    """Flipped, dropped and inserted bytes: the reader loads the file or raises InputError."""
    glb = bytearray(valid_glb(np.random.default_rng(3)))
    for _ in range(data.draw(st.integers(1, 8))):
        kind = data.draw(st.sampled_from(["flip", "drop", "insert", "cut"]))
        at = data.draw(st.integers(0, len(glb) - 1))
        if kind == "flip":
            glb[at] ^= 1 << data.draw(st.integers(0, 7))
        elif kind == "drop":
            del glb[at]
        elif kind == "insert":
            glb.insert(at, data.draw(st.integers(0, 255)))
        else:
            del glb[at:]
        if not glb:
            break
    path = tmp_path_factory.mktemp("fuzz") / "f.glb"
    path.write_bytes(bytes(glb))
    try:
        read_gltf(path)
    except InputError as error:
        assert_own_message(error)


json_values = st.recursive(
    st.none()
    | st.booleans()
    | st.integers(-5, 10**6)
    | st.floats(allow_nan=True)
    | st.text(max_size=5),
    lambda inner: (
        st.lists(inner, max_size=3) | st.dictionaries(st.text(max_size=8), inner, max_size=3)
    ),
    max_leaves=6,
)


@given(st.data())
def test_fuzzed_documents_fail_cleanly(tmp_path_factory, data):
    """Any value of the document replaced by arbitrary JSON: load or InputError, nothing else."""
    folder = tmp_path_factory.mktemp("doc")

    def paths(node, prefix=()):
        yield prefix
        if isinstance(node, dict):
            for key, value in node.items():
                yield from paths(value, (*prefix, key))
        elif isinstance(node, list):
            for i, value in enumerate(node):
                yield from paths(value, (*prefix, i))

    def change(document):
        for _ in range(data.draw(st.integers(1, 3))):
            where = data.draw(st.sampled_from(list(paths(document))[1:]))
            parent = document
            for key in where[:-1]:
                parent = parent[key]
            parent[where[-1]] = data.draw(json_values)

    try:
        read_gltf(document_with(folder, change))
    except InputError as error:
        assert_own_message(error)


#: Values of every JSON type (and numbers Python's JSON accepts), put where a document holds
#: others: objects, lists, strings (NaN-like too), integers (negative, beyond 32 bits, beyond a
#: float), fractions, non-finite numbers, null and booleans.
MUTANTS = ({}, {"a": 1}, [], [0], [{}], [[]], "", "x", "NaN", "-Infinity", "0", 0, 1, 2, 3, -1,
           2**31, 10**30, 10**400, 0.5, -0.5, 1e308, float("nan"), float("inf"), None, True, False)  # fmt: skip


def value_paths(node, prefix=()):
    """The path of every value inside ``node`` (accessor bounds left out: nothing reads them)."""
    if prefix:
        yield prefix
    if isinstance(node, dict):
        items = node.items()
    elif isinstance(node, list):
        items = enumerate(node)
    else:
        return
    for key, value in items:
        if key not in ("min", "max"):
            yield from value_paths(value, (*prefix, key))


def mutate(document, rng: random.Random, kinds: Counter) -> None:
    """One or two values replaced by a value of another type, or a member deleted."""
    for _ in range(rng.choice((1, 1, 2))):
        *parents, key = rng.choice(list(value_paths(document)))
        parent = document
        for step in parents:
            parent = parent[step]
        before = type(parent[key]).__name__
        if isinstance(parent, dict) and rng.random() < 0.1:
            del parent[key]
            kinds[before, "deleted"] += 1
        else:
            parent[key] = copy.deepcopy(rng.choice(MUTANTS))
            kinds[before, type(parent[key]).__name__] += 1


def glb_of(document: dict, binary: bytes) -> bytes:
    text = json.dumps(document).encode()
    text += b" " * ((-len(text)) % 4)
    body = struct.pack("<II", len(text), 0x4E4F534A) + text + binary
    return struct.pack("<III", 0x46546C67, 2, 12 + len(body)) + body


def mutation_sources(folder: Path) -> list[tuple[str, dict, bytes | None, int]]:
    """Valid documents to mutate: (file name, document, GLB binary chunk or None, cases).
    A .gltf's buffers lie in ``folder``."""
    sources = []
    document = json.loads(document_with(folder, lambda d: None).read_text())
    sources.append(("doc.gltf", document, None, 600))
    # Interleaved, sparse and NORMAL targets, names, weights, a strip, node transforms, a
    # child, a skin, the root's slider order and ranges, a required extension.
    b = Builder()
    positions, indices = quad()
    position, normal = b.interleaved(positions, np.tile([0.0, 0.0, 1.0], (4, 1)))
    smile = b.sparse(4, rows=[1, 3], values=[[0.0, 0.5, 0.0], [0.25, 0.0, 0.0]])
    frown = b.accessor(np.tile([0.0, -0.1, 0.0], (4, 1)))
    bend = b.accessor(np.tile([0.0, 0.1, 0.0], (4, 1)))
    prim = {"attributes": {"POSITION": position, "NORMAL": normal}, "indices": b.accessor(indices, "<u2", minmax=False),
            "targets": [{"POSITION": smile, "NORMAL": bend}, {"POSITION": frown, "NORMAL": bend}]}  # fmt: skip
    mesh = b.mesh(
        [prim, dict(prim, mode=5)], names=["smile", "frown"], weights=[0.25, 0.0], name="head"
    )
    child = b.node(root=False, mesh=mesh, weights=[0.5, 0.5], translation=[1, 2, 3],
                   rotation=[0, 0, 0.6, 0.8], scale=[1, -1, 1])  # fmt: skip
    b.node(children=[child], matrix=[1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1], name="root")
    b.node(mesh=mesh, skin=0)
    b.doc["extras"] = {"targetNames": ["frown", "smile"], "targetRanges": {"smile": [-1, 2]}}
    b.doc["extensionsUsed"] = b.doc["extensionsRequired"] = ["KHR_mesh_quantization"]
    glb = b.glb()
    (length,) = struct.unpack_from("<I", glb, 12)
    sources.append(("rich.glb", json.loads(glb[20 : 20 + length]), glb[20 + length :], 600))
    embedded = json.loads(b.write_gltf(folder / "embedded.gltf", embed=True).read_text())
    sources.append(("embedded.gltf", embedded, None, 400))
    sceneless = {key: value for key, value in embedded.items() if key not in ("scene", "scenes")}
    sources.append(("sceneless.gltf", sceneless, None, 300))
    face = default_face_path().read_bytes()
    (length,) = struct.unpack_from("<I", face, 12)
    sources.append(("face.glb", json.loads(face[20 : 20 + length]), face[20 + length :], 150))
    for sample in ("SimpleMorph", "AnimatedMorphCube", "MorphPrimitivesTest"):
        given = SAMPLES / sample / "glTF"
        if given.is_dir():
            for file in given.iterdir():  # its buffers and images
                if file.suffix != ".gltf":
                    shutil.copyfile(file, folder / file.name)
            sources.append(
                (f"{sample}.gltf", json.loads((given / f"{sample}.gltf").read_text()), None, 400)
            )
    return sources


def test_mutated_documents_load_or_fail_with_our_own_message(tmp_path):
    """Valid documents (the builder's, the embedded face's, Khronos samples where present) with
    values replaced by values of other JSON types, thousands of times: each loads as a model
    (which is written back as GLB, the source document copied) or fails with one InputError line
    of the reader's (or writer's) own (the issue's mutations ended 34 of 600
    times as 'malformed glTF (TypeError: unhashable type: 'dict')')."""
    rng = random.Random(20240607)
    kinds, outcomes, unclean = Counter(), Counter(), []
    for name, document, binary, cases in mutation_sources(tmp_path):
        text, path = json.dumps(document), tmp_path / f"mutated-{name}"
        for _ in range(cases):
            mutated = json.loads(text)
            mutate(mutated, rng, kinds)
            data = json.dumps(mutated).encode() if binary is None else glb_of(mutated, binary)
            path.write_bytes(data)
            try:
                model = read_gltf(path)
                outcomes["model"] += 1
                # Written back (convert, a posed export): a GLB, or one line of our own.
                glb_bytes(model)
                glb_bytes(model, pose=np.full(model.n_targets, 0.5))
                outcomes["written back"] += 1
            except InputError as error:
                outcomes["InputError"] += 1
                if PYTHON_ERROR.search(error.problem) or "\n" in str(error):
                    unclean.append(f"{name}: {error.problem}")
    assert not unclean, f"{len(unclean)} messages are Python's: {unclean[:10]}"
    total = sum(outcomes.values())
    assert total >= 2000 and outcomes["model"] > 0.08 * total, outcomes  # not all refused
    assert outcomes["written back"] > 0.85 * outcomes["model"], outcomes  # the rest: clean refusals
    # The mutations reach what the issue found: objects and lists where an index or a code is.
    assert kinds["int", "dict"] > 50 and kinds["int", "list"] > 100, kinds
    assert kinds["dict", "int"] > 100 and kinds["list", "str"] > 40, kinds


def test_an_independent_reader_sees_the_same_rig(tmp_path):
    """pygltflib (another implementation) parses what we write: names, counts, sparse targets."""
    pygltflib = pytest.importorskip("pygltflib")
    face = load_model(default_face_path())
    write_glb(tmp_path / "face.glb", face)
    gltf = pygltflib.GLTF2().load(str(tmp_path / "face.glb"))
    assert gltf.extras["targetNames"] == list(face.names)
    head = gltf.meshes[0]
    assert head.name == "head" and len(head.primitives[0].targets) == len(
        head.extras["targetNames"]
    )
    position = gltf.accessors[head.primitives[0].attributes.POSITION]
    assert position.count == face.parts[0].vertex_count
    blob = gltf.binary_blob()
    jaw = head.extras["targetNames"].index("jawOpen")
    target = gltf.accessors[head.primitives[0].targets[jaw]["POSITION"]]
    rows = np.frombuffer(
        blob,
        "<u2",
        target.sparse.count,
        gltf.bufferViews[target.sparse.indices.bufferView].byteOffset,
    )
    values = np.frombuffer(
        blob,
        "<f4",
        3 * target.sparse.count,
        gltf.bufferViews[target.sparse.values.bufferView].byteOffset,
    )
    expected = face.dense_deltas()[face.target_index("jawOpen"), : face.parts[0].vertex_count]
    assert np.array_equal(values.reshape(-1, 3), expected[rows].astype(np.float32))
    assert np.count_nonzero(np.abs(expected).max(axis=1)) == target.sparse.count


def test_deep_node_chains_load_and_shared_children_are_refused(tmp_path):
    b = Builder()
    positions, indices = quad()
    prim = {"attributes": {"POSITION": b.accessor(positions)}, "indices": b.accessor(indices, "<u2", minmax=False),
            "targets": [{"POSITION": b.accessor(np.ones((4, 3)))}]}  # fmt: skip
    mesh = b.mesh([prim], names=["t"])
    depth = 3000  # deeper than Python's recursion limit
    b.node(root=True, children=[1])
    for k in range(1, depth):
        b.node(
            root=False,
            children=[k + 1] if k + 1 < depth else [],
            **({"mesh": mesh} if k == depth - 1 else {}),
        )
    model = read_gltf(b.write_gltf(tmp_path / "deep.gltf"))
    assert model.n_vertices == 4
    document = json.loads((tmp_path / "deep.gltf").read_text())
    document["nodes"][0]["children"] = [1, 1]  # the same child twice
    (tmp_path / "shared.gltf").write_text(json.dumps(document))
    with pytest.raises(InputError, match="reached twice"):
        read_gltf(tmp_path / "shared.gltf")


def test_absurd_sizes_and_nesting_are_errors_not_crashes(tmp_path):
    b = Builder()
    positions, _ = quad()
    b.doc["accessors"].append({"componentType": 5126, "count": 10**12, "type": "VEC3"})
    prim = {"attributes": {"POSITION": b.accessor(positions)}, "targets": [{"POSITION": 1}]}
    b.node(mesh=b.mesh([prim]))
    # The builder appended the absurd accessor first: it is accessor 0; point the target at it.
    b.doc["meshes"][0]["primitives"][0]["targets"][0]["POSITION"] = 0
    with pytest.raises(InputError, match="has 1000000000000 elements, its primitive has 4"):
        read_gltf(b.write_gltf(tmp_path / "huge.gltf"))
    (tmp_path / "nested.gltf").write_text("[" * 100_000 + "]" * 100_000)
    with pytest.raises(InputError):
        read_gltf(tmp_path / "nested.gltf")


def test_a_part_without_triangles_stays_without_triangles(tmp_path, rng):
    neutral = rng.normal(size=(7, 3))
    parts = [MeshPart("face", 0, 3, 0, 1), MeshPart("points", 3, 7, 1, 1)]
    model = BlendshapeModel(
        neutral, rng.normal(size=(1, 7, 3)), ["t"], faces=[[0, 1, 2]], parts=parts
    )
    write_glb(tmp_path / "p.glb", model)
    back = read_gltf(tmp_path / "p.glb")
    assert back.faces.tolist() == [[0, 1, 2]] and back.n_vertices == 7
