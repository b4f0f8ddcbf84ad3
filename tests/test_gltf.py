"""glTF/GLB morph targets: the Khronos samples, every accessor feature, round trips, bad files."""

import json
import struct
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
    except InputError:
        pass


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
    except InputError:
        pass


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
