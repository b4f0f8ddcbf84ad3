"""glTF 2.0 morph targets (``.gltf`` + buffers, ``.glb``): reading and writing.

The reader decodes the document itself (json + numpy), so the core needs no file-format library
and every malformed input ends in one :class:`InputError`.  What it reads:

* POSITION targets, and NORMAL targets where every primitive with targets has them;
* accessors with interleaved buffer views (``byteStride``), sparse accessors, normalized and
  quantized integer components (KHR_mesh_quantization), external, embedded (data URI) and GLB
  buffers;
* target names from ``mesh.extras.targetNames`` (else ``target_0``, ...), default weights from
  ``node.weights`` or ``mesh.weights``;
* every mesh instance of the default scene, depth-first over its nodes in listed order, each
  instance's primitives in order; meshes without targets are kept as static geometry; primitives
  with the same target name share one slider (a mesh without it gets zero delta);
* node transforms: positions by the world matrix, deltas by its linear part, normals by its
  inverse transpose.  Skinned meshes are taken in their bind pose (the spec ignores their node
  transform).

Vertices keep the file's order within each primitive: nothing is merged or reordered.

Hostile files are refused before they cost anything: external buffers resolve only to regular
files inside the model's folder (after symlinks; never an absolute path, a URL or ``..`` out of
it), their size checked against ``byteLength`` before reading; data URIs are decoded only up to
``byteLength``; every accessor is backed by the file's bytes (only morph targets may be zeros
plus sparse values, with their primitive's vertex count); vertex, triangle, target, non-zero and
decoded-value counts are capped by :data:`blendatten_core.tolerances.LIMITS`; a mesh whose
``extras.targetNames`` repeats a name is refused (its targets would silently merge).
"""

from __future__ import annotations

import base64
import json
import math
import struct
import urllib.parse
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import scipy.sparse as sp

from ..errors import InputError
from ..geometry import vertex_normals
from ..model import BlendshapeModel, MeshPart
from ..tolerances import LIMITS
from .files import read_file, write_atomic
from .gltf_source import GltfOrigin, slider_extras, source_glb_bytes

GLB_MAGIC = 0x46546C67
CHUNK_JSON = 0x4E4F534A
CHUNK_BIN = 0x004E4942
COMPONENT_TYPES = {
    5120: np.dtype("<i1"),
    5121: np.dtype("<u1"),
    5122: np.dtype("<i2"),
    5123: np.dtype("<u2"),
    5125: np.dtype("<u4"),
    5126: np.dtype("<f4"),
}
NORMALIZED_DIVISOR = {5120: 127.0, 5121: 255.0, 5122: 32767.0, 5123: 65535.0}
TYPE_WIDTHS = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4, "MAT2": 4, "MAT3": 9, "MAT4": 16}
ARRAY_BUFFER, ELEMENT_ARRAY_BUFFER = 34962, 34963
POINTS, TRIANGLES, TRIANGLE_STRIP, TRIANGLE_FAN = 0, 4, 5, 6

#: Required extensions that leave geometry readable as it is.
HARMLESS_EXTENSION_PREFIXES = ("KHR_materials_", "KHR_texture_", "KHR_lights_", "EXT_texture_")
SUPPORTED_EXTENSIONS = {"KHR_mesh_quantization"}
COMPRESSION_ADVICE = {
    "EXT_meshopt_compression": "gltfpack -noq -i IN.glb -o OUT.glb",
    "KHR_meshopt_compression": "gltfpack -noq -i IN.glb -o OUT.glb",
    "KHR_draco_mesh_compression": "gltf-transform copy IN.glb OUT.glb (with --decode draco)",
}


class _MalformedError(Exception):
    """Raised inside the reader; turned into InputError(path, message) at the top."""


def _fail(problem: str):
    raise _MalformedError(problem)


def _obj(value: Any, what: str) -> dict:
    if not isinstance(value, dict):
        _fail(f"{what} must be an object")
    return value


def _int(value: Any, what: str, minimum: int = 0) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < minimum:
        _fail(f"{what} must be an integer >= {minimum}, got {value!r}")
    return value


def _item(document: dict, kind: str, index: Any) -> dict:
    array = document.get(kind)
    if not isinstance(array, list):
        _fail(f"the file has no {kind}")
    index = _int(index, f"{kind} index")
    if index >= len(array):
        _fail(f"{kind} index {index} is out of range ({len(array)} {kind})")
    return _obj(array[index], f"{kind}[{index}]")


class _Reader:
    def __init__(self, path: Path, document: dict, glb_buffer: bytes | None):
        self.path = path
        self.document = document
        self.glb_buffer = glb_buffer
        self._buffers: dict[int, bytes] = {}
        self._decoded = 0  # values decoded so far, against LIMITS.max_decoded_values

    # -- buffers and accessors -----------------------------------------------------------

    def buffer(self, index: int) -> bytes:
        if index in self._buffers:
            return self._buffers[index]
        spec = _item(self.document, "buffers", index)
        length = _int(spec.get("byteLength"), f"buffers[{index}].byteLength", 1)
        uri = spec.get("uri")
        if uri is None:
            if index != 0 or self.glb_buffer is None:
                _fail(f"buffers[{index}] has no uri and there is no GLB binary chunk")
            data = self.glb_buffer
        elif not isinstance(uri, str):
            _fail(f"buffers[{index}].uri must be a string")
        elif uri.startswith("data:"):
            data = _data_uri(uri, length, f"buffers[{index}]")
        else:
            file = self.external_file(uri, f"buffers[{index}]")
            try:
                data = read_file(file, "a glTF buffer", length=length)
            except InputError as error:
                if not file.exists():
                    _fail(f"missing buffer file {file.name} (buffers[{index}])")
                _fail(f"buffers[{index}] ({file.name}) {error.problem}")
        if len(data) < length:
            _fail(f"buffers[{index}] is truncated: {len(data)} of {length} bytes")
        self._buffers[index] = data
        return data

    def external_file(self, uri: str, what: str) -> Path:
        """The file a relative ``uri`` names, which must lie inside the model's folder."""
        parts = urllib.parse.urlsplit(uri)
        relative = urllib.parse.unquote(uri)
        if parts.scheme or parts.netloc or relative.startswith("/") or "\0" in relative:
            _fail(f"{what}.uri {uri!r}: only files in the model's folder (or data: URIs) are read")
        folder = self.path.parent.resolve()
        try:
            file = (folder / relative).resolve()
        except (OSError, RuntimeError):  # a symlink loop
            _fail(f"{what}.uri {uri!r} cannot be resolved")
        if not file.is_relative_to(folder):
            _fail(f"{what}.uri {uri!r} points outside the model's folder")
        return file

    def _view(self, index: Any) -> tuple[bytes, int, int, int | None]:
        view = _item(self.document, "bufferViews", index)
        data = self.buffer(_int(view.get("buffer"), "bufferView.buffer"))
        offset = _int(view.get("byteOffset", 0), "bufferView.byteOffset")
        length = _int(view.get("byteLength"), "bufferView.byteLength", 1)
        if offset + length > len(data):
            _fail(f"bufferViews[{index}] runs past the end of its buffer")
        stride = view.get("byteStride")
        if stride is not None:
            stride = _int(stride, "bufferView.byteStride", 4)
        return data, offset, length, stride

    def _strided(self, view_index, byte_offset, count, dtype, width, what) -> np.ndarray:
        data, view_offset, view_length, stride = self._view(view_index)
        element = dtype.itemsize * width
        stride = stride or element
        if stride < element:
            _fail(f"{what}: byteStride {stride} is smaller than an element ({element} bytes)")
        start = view_offset + _int(byte_offset, f"{what}.byteOffset")
        if count and start + stride * (count - 1) + element > view_offset + view_length:
            _fail(f"{what} runs past the end of its buffer view")
        if count == 0:
            return np.zeros((0, width), dtype=dtype)
        return np.ndarray(
            (count, width), dtype=dtype, buffer=data, offset=start, strides=(stride, dtype.itemsize)
        )

    def accessor(
        self, index: Any, what: str, *, integers: bool = False, count: int | None = None
    ) -> np.ndarray:
        """(count, width) float64 values (integers: (count,) int64).  ``count``: the number of
        elements the accessor must have (a morph target's: its primitive's vertices); only such
        an accessor may lack a buffer view (zeros plus its sparse values)."""
        spec = _item(self.document, "accessors", index)
        what = f"{what} (accessors[{index}])"
        kind = spec.get("componentType")
        if kind not in COMPONENT_TYPES:
            _fail(f"{what}: unknown componentType {kind!r}")
        width = TYPE_WIDTHS.get(spec.get("type"))
        if width is None:
            _fail(f"{what}: unknown type {spec.get('type')!r}")
        expected, count = count, _int(spec.get("count"), f"{what}.count", 1)
        if expected is not None and count != expected:
            _fail(f"{what} has {count} elements, its primitive has {expected} vertices")
        self._decoded += count * width
        if self._decoded > LIMITS.max_decoded_values:
            _fail(
                f"{what}: the accessors decode to more than {LIMITS.max_decoded_values} values "
                "(the limit; are accessors reused many times?)"
            )
        dtype = COMPONENT_TYPES[kind]
        if "bufferView" in spec:
            raw = self._strided(
                spec["bufferView"], spec.get("byteOffset", 0), count, dtype, width, what
            )
            values = raw.astype(np.int64 if integers else np.float64)
        else:
            # Its size is not backed by the file's bytes: only a morph target's count is known.
            if expected is None:
                _fail(f"{what} has no buffer view (only morph targets may be sparse over zeros)")
            values = np.zeros((count, width), dtype=np.int64 if integers else np.float64)
        if "sparse" in spec:
            sparse = _obj(spec["sparse"], f"{what}.sparse")
            changed = _int(sparse.get("count"), f"{what}.sparse.count", 1)
            where = _obj(sparse.get("indices"), f"{what}.sparse.indices")
            index_type = where.get("componentType")
            if index_type not in (5121, 5123, 5125):
                _fail(f"{what}: sparse indices must be unsigned integers")
            rows = self._strided(
                where.get("bufferView"), where.get("byteOffset", 0), changed,
                COMPONENT_TYPES[index_type], 1, f"{what}.sparse.indices",
            )[:, 0].astype(np.int64)  # fmt: skip
            if rows.size and rows.max() >= count:
                _fail(f"{what}: a sparse index is out of range")
            given = _obj(sparse.get("values"), f"{what}.sparse.values")
            replacement = self._strided(
                given.get("bufferView"), given.get("byteOffset", 0), changed, dtype, width,
                f"{what}.sparse.values",
            )  # fmt: skip
            values[rows] = replacement
        if integers:
            if kind == 5126:
                _fail(f"{what}: indices must be integers")
            return values[:, 0]
        if spec.get("normalized"):
            if kind not in NORMALIZED_DIVISOR:
                _fail(f"{what}: only integer components can be normalized")
            values = np.maximum(values / NORMALIZED_DIVISOR[kind], -1.0)
        if not np.isfinite(values).all():
            _fail(f"{what} contains NaN or Inf")
        return values

    # -- scene traversal -----------------------------------------------------------------

    def mesh_instances(self) -> list[tuple[dict, int, np.ndarray, bool]]:
        """(node, mesh index, world matrix, skinned) for every mesh instance, depth-first."""
        document = self.document
        nodes = document.get("nodes", [])
        if not isinstance(nodes, list):
            _fail("nodes must be a list")
        scenes = document.get("scenes")
        if isinstance(scenes, list) and scenes:
            scene = _item(document, "scenes", document.get("scene", 0))
            roots = scene.get("nodes", [])
        else:  # no scene: every node that is nobody's child
            children = {
                c for node in nodes if isinstance(node, dict) for c in node.get("children", [])
            }
            roots = [i for i in range(len(nodes)) if i not in children]
            if not nodes:
                meshes = document.get("meshes", [])
                return [
                    ({}, i, np.eye(4), False)
                    for i in range(len(meshes) if isinstance(meshes, list) else 0)
                ]
        if not isinstance(roots, list):
            _fail("scene.nodes must be a list")
        instances = []
        # Depth-first in listed order, without recursion (deep files must not overflow the
        # stack).  glTF nodes form trees: a node reached twice is a cycle or a shared child.
        seen: set[int] = set()
        stack = [(root, np.eye(4)) for root in reversed(roots)]
        while stack:
            index, parent = stack.pop()
            node = _item(document, "nodes", index)
            if index in seen:
                _fail(f"node {index} is reached twice: the node hierarchy is not a tree")
            seen.add(index)
            world = parent @ _local_matrix(node, index)
            if "mesh" in node:
                mesh = _int(node["mesh"], f"nodes[{index}].mesh")
                instances.append((node, mesh, world, "skin" in node))
            children = node.get("children", [])
            if not isinstance(children, list):
                _fail(f"nodes[{index}].children must be a list")
            stack.extend((child, world) for child in reversed(children))
        return instances


def _data_uri(uri: str, length: int, what: str) -> bytes:
    """The first ``length`` bytes of a base64 data URI, refused before decoding when it holds
    fewer (the URI's size is capped by the file it is in; only what the buffer needs is decoded)."""
    header, comma, payload = uri.partition(",")
    if not comma or not header.endswith(";base64"):
        _fail(f"{what} has a malformed data URI (expected data:...;base64,...)")
    needed = 4 * -(-length // 3)  # base64 characters that encode ``length`` bytes
    holds = len(payload) * 3 // 4 - payload[-2:].count("=")
    if holds < length:
        _fail(f"{what} is truncated: its data URI holds {max(holds, 0)} of {length} bytes")
    try:
        return base64.b64decode(payload[:needed], validate=True)
    except ValueError:
        _fail(f"{what} has a malformed data URI")


def _local_matrix(node: dict, index: int) -> np.ndarray:
    def numbers(key, size, default):
        value = node.get(key, default)
        if (
            not isinstance(value, list)
            or len(value) != size
            or not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in value)
            or not all(math.isfinite(v) for v in value)
        ):
            _fail(f"nodes[{index}].{key} must be {size} finite numbers")
        return np.array(value, dtype=np.float64)

    if "matrix" in node:
        return numbers("matrix", 16, None).reshape(4, 4).T  # stored column-major
    t = numbers("translation", 3, [0, 0, 0])
    x, y, z, w = numbers("rotation", 4, [0, 0, 0, 1])
    s = numbers("scale", 3, [1, 1, 1])
    norm = math.sqrt(x * x + y * y + z * z + w * w)
    if norm == 0.0:
        _fail(f"nodes[{index}].rotation is a zero quaternion")
    x, y, z, w = x / norm, y / norm, z / norm, w / norm
    rotation = np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )
    matrix = np.eye(4)
    matrix[:3, :3] = rotation * s[None, :]
    matrix[:3, 3] = t
    return matrix


def _triangles(mode: int, indices: np.ndarray) -> np.ndarray:
    if mode == TRIANGLES:
        return indices[: len(indices) // 3 * 3].reshape(-1, 3)
    if mode == TRIANGLE_STRIP:
        i = np.arange(max(len(indices) - 2, 0))
        even = (i % 2) == 0
        a = np.where(even, indices[i], indices[i + 1])
        b = np.where(even, indices[i + 1], indices[i])
        return np.column_stack([a, b, indices[i + 2]]) if i.size else np.zeros((0, 3), np.int64)
    if mode == TRIANGLE_FAN:
        i = np.arange(1, max(len(indices) - 1, 1))
        if not i.size:
            return np.zeros((0, 3), np.int64)
        return np.column_stack([np.full(i.size, indices[0]), indices[i], indices[i + 1]])
    return np.zeros((0, 3), np.int64)  # points and lines: vertices kept, nothing to shade


def _parse_container(path: Path, data: bytes) -> tuple[dict, bytes | None]:
    if not data:
        _fail("empty file")
    if data[:4] == b"glTF":
        if len(data) < 20:
            _fail("truncated GLB header")
        _, version, length = struct.unpack_from("<III", data, 0)
        if version != 2:
            _fail(f"GLB version {version}; only glTF 2.0 is supported")
        if length > len(data):
            _fail(f"truncated GLB: the header says {length} bytes, the file has {len(data)}")
        chunk_length, chunk_type = struct.unpack_from("<II", data, 12)
        if chunk_type != CHUNK_JSON or 20 + chunk_length > length:
            _fail("corrupt GLB: the first chunk is not a complete JSON chunk")
        text = data[20 : 20 + chunk_length]
        binary = None
        offset = 20 + chunk_length
        if offset + 8 <= length:
            bin_length, bin_type = struct.unpack_from("<II", data, offset)
            if bin_type == CHUNK_BIN:
                if offset + 8 + bin_length > length:
                    _fail("truncated GLB: the binary chunk is cut short")
                binary = data[offset + 8 : offset + 8 + bin_length]
    else:
        text = data
        binary = None
    try:
        document = json.loads(text.decode("utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as error:
        _fail(f"not a glTF file (its JSON does not parse: {error})")
    return _obj(document, "the glTF document"), binary


def _check_extensions(document: dict) -> None:
    required = document.get("extensionsRequired", [])
    if not isinstance(required, list):
        _fail("extensionsRequired must be a list")
    for name in required:
        if name in COMPRESSION_ADVICE:
            _fail(
                f"uses {name}, which blendatten does not decode; decompress it first, "
                f"e.g. {COMPRESSION_ADVICE[name]}"
            )
        if name not in SUPPORTED_EXTENSIONS and not str(name).startswith(
            HARMLESS_EXTENSION_PREFIXES
        ):
            _fail(f"requires the unsupported extension {name}")


def read_gltf(
    path: str | Path, progress: Callable[[int, int], None] | None = None
) -> BlendshapeModel:
    """Load a ``.gltf`` or ``.glb`` file as one model (see the module docstring)."""
    path = Path(path)
    data = read_file(path, "a glTF file")
    try:
        # Untrusted numbers (NaN bit patterns, overflowing transforms) are checked after
        # decoding, not trapped half-way.
        with np.errstate(all="ignore"):
            return _read(path, data, progress)
    except _MalformedError as error:
        raise InputError(path, str(error)) from None
    except ValueError as error:  # from BlendshapeModel: shapes, NaN, names
        raise InputError(path, str(error)) from None
    except RecursionError:
        raise InputError(path, "malformed glTF (nested too deeply)") from None
    except MemoryError:
        raise InputError(path, "malformed glTF (asks for more memory than there is)") from None
    except (
        KeyError,
        IndexError,
        TypeError,
        AttributeError,
        OverflowError,
        FloatingPointError,
    ) as error:
        raise InputError(path, f"malformed glTF ({type(error).__name__}: {error})") from None


def _read(path: Path, data: bytes, progress) -> BlendshapeModel:
    document, binary = _parse_container(path, data)
    asset = _obj(document.get("asset", {}), "asset")
    version = str(asset.get("version", ""))
    if not version.startswith("2."):
        _fail(f"glTF version {version or '(missing)'}; only glTF 2.0 is supported")
    _check_extensions(document)
    reader = _Reader(path, document, binary)

    # Slider order: the root's extras.targetNames (which this project writes), then first seen.
    root_extras = document.get("extras")
    listed = root_extras.get("targetNames") if isinstance(root_extras, dict) else None
    names: list[str] = []
    if isinstance(listed, list) and all(isinstance(t, str) and t for t in listed):
        names = list(dict.fromkeys(listed))  # only an order: repeats merge nothing
    name_index = {name: k for k, name in enumerate(names)}
    nonzeros = 0
    defaults: dict[str, float] = {}
    positions, normals, faces, parts = [], [], [], []
    delta_rows, delta_cols, delta_vals = [], [], []
    normal_rows, normal_cols, normal_vals = [], [], []
    all_normals, all_normal_targets = True, True
    vertex_count = face_count = 0
    instances = reader.mesh_instances()
    mesh_targets: dict[int, tuple[str, ...]] = {}  # for writing the document back
    for number, (node, mesh_index, world, skinned) in enumerate(instances):
        if progress:
            progress(number, len(instances))
        mesh = _item(document, "meshes", mesh_index)
        matrix = np.eye(4) if skinned else world
        linear = matrix[:3, :3]
        try:
            normal_matrix = np.linalg.inv(linear).T
        except np.linalg.LinAlgError:
            _fail(f"meshes[{mesh_index}] is placed by a singular node transform")
        flip = np.linalg.det(linear) < 0
        primitives = mesh.get("primitives")
        if not isinstance(primitives, list) or not primitives:
            _fail(f"meshes[{mesh_index}] has no primitives")
        target_counts = {len(p.get("targets", [])) for p in primitives if isinstance(p, dict)}
        if len(target_counts) > 1:
            _fail(f"meshes[{mesh_index}]: its primitives have different numbers of targets")
        extras = mesh.get("extras") if isinstance(mesh.get("extras"), dict) else {}
        target_names = extras.get("targetNames")
        count = target_counts.pop() if target_counts else 0
        if not (
            isinstance(target_names, list)
            and len(target_names) == count
            and all(isinstance(t, str) and t for t in target_names)
        ):
            target_names = [f"target_{k}" for k in range(count)]
        if len(set(target_names)) != len(target_names):
            # Two targets of one mesh would silently add up into one slider.
            repeated = next(t for k, t in enumerate(target_names) if t in target_names[:k])
            _fail(f"meshes[{mesh_index}].extras.targetNames lists {repeated!r} twice")
        mesh_targets[mesh_index] = tuple(target_names)
        weights = node.get("weights", mesh.get("weights", []))
        if isinstance(weights, list) and len(weights) == count:
            for name, value in zip(target_names, weights, strict=True):
                if isinstance(value, (int, float)) and math.isfinite(value):
                    defaults.setdefault(name, float(value))
        for name in target_names:
            if name not in name_index:
                name_index[name] = len(names)
                names.append(name)
        if len(names) > LIMITS.max_targets:
            _fail(f"more than {LIMITS.max_targets} targets (the limit)")
        mesh_name = mesh.get("name") or node.get("name") or f"mesh{mesh_index}"
        for p, primitive in enumerate(primitives):
            primitive = _obj(primitive, f"meshes[{mesh_index}].primitives[{p}]")
            attributes = _obj(primitive.get("attributes"), "primitive.attributes")
            if "POSITION" not in attributes:
                _fail(f"meshes[{mesh_index}].primitives[{p}] has no POSITION")
            local = reader.accessor(attributes["POSITION"], "POSITION")
            if local.shape[1] != 3:
                _fail("POSITION must be VEC3")
            n = len(local)
            if vertex_count + n > LIMITS.max_vertices:
                _fail(f"the scene has more than {LIMITS.max_vertices} vertices (the limit)")
            positions.append(local @ linear.T + matrix[:3, 3])
            if "NORMAL" in attributes:
                normal = reader.accessor(attributes["NORMAL"], "NORMAL", count=n)
                normal = normal[:, :3] @ normal_matrix.T
                length = np.linalg.norm(normal, axis=1, keepdims=True)
                normals.append(
                    np.divide(normal, length, out=np.zeros_like(normal), where=length > 0)
                )
            else:
                all_normals = False
                normals.append(np.zeros((n, 3)))
            if "indices" in primitive:
                indices = reader.accessor(primitive["indices"], "indices", integers=True)
            else:
                indices = np.arange(n, dtype=np.int64)
            if indices.size and indices.max() >= n:
                _fail(f"meshes[{mesh_index}].primitives[{p}]: an index exceeds its {n} vertices")
            mode = primitive.get("mode", TRIANGLES)
            triangles = _triangles(mode, indices)
            if face_count + len(triangles) > LIMITS.max_triangles:
                _fail(f"the scene has more than {LIMITS.max_triangles} triangles (the limit)")
            if flip:
                triangles = triangles[:, ::-1]
            faces.append(triangles + vertex_count)
            targets = primitive.get("targets", [])
            if not isinstance(targets, list):
                _fail("primitive.targets must be a list")
            for k, target in enumerate(targets):
                target = _obj(target, "morph target")
                column = name_index[target_names[k]]
                if "POSITION" in target:
                    delta = reader.accessor(target["POSITION"], "target POSITION", count=n)
                    if delta.shape != (n, 3):
                        _fail(f"a POSITION target has {len(delta)} vertices, its primitive has {n}")
                    _collect(
                        delta @ linear.T, vertex_count, column, delta_rows, delta_cols, delta_vals
                    )
                    nonzeros += delta_vals[-1].size
                    if nonzeros > LIMITS.max_delta_nonzeros:
                        _fail(f"more than {LIMITS.max_delta_nonzeros} non-zero deltas (the limit)")
                if "NORMAL" in target:
                    delta = reader.accessor(target["NORMAL"], "target NORMAL", count=n)
                    if delta.shape != (n, 3):
                        _fail(f"a NORMAL target has {len(delta)} vertices, its primitive has {n}")
                    _collect(
                        delta @ normal_matrix.T,
                        vertex_count,
                        column,
                        normal_rows,
                        normal_cols,
                        normal_vals,
                    )
                else:
                    all_normal_targets = False
            name = mesh_name if len(primitives) == 1 else f"{mesh_name}.{p}"
            parts.append(
                MeshPart(
                    name, vertex_count, vertex_count + n, face_count, face_count + len(triangles)
                )
            )
            vertex_count += n
            face_count += len(triangles)
    if progress:
        progress(len(instances), len(instances))
    if vertex_count == 0:
        _fail("the default scene has no mesh")
    if not names:
        _fail("no morph targets: nothing to pose")
    shape = (3 * vertex_count, len(names))
    deltas = _sparse(delta_rows, delta_cols, delta_vals, shape)
    normal_deltas = None
    if all_normal_targets and normal_vals:
        normal_deltas = _sparse(normal_rows, normal_cols, normal_vals, shape)
    ranges = _target_ranges(document, names)
    return BlendshapeModel(
        np.concatenate(positions),
        deltas,
        names,
        faces=np.concatenate(faces),
        ranges=ranges,
        normals=np.concatenate(normals) if all_normals else None,
        normal_deltas=normal_deltas,
        default_weights=[defaults.get(name, 0.0) for name in names],
        parts=parts,
        units="m",
        units_source="glTF: metres by the specification",
        up="y",
        up_source="glTF: y up by the specification",
        origin=GltfOrigin(path, document, reader, mesh_targets),
    )


def _collect(delta, first_vertex, column, rows, cols, vals):
    vertex, axis = np.nonzero(delta)
    rows.append(3 * (vertex + first_vertex) + axis)
    cols.append(np.full(vertex.size, column))
    vals.append(delta[vertex, axis])


def _sparse(rows, cols, vals, shape) -> sp.csc_matrix:
    if not vals:
        return sp.csc_matrix(shape)
    return sp.csc_matrix(
        (np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=shape
    )


def _target_ranges(document: dict, names: list[str]):
    """Slider ranges stored in the root extras by this project's writer (else 0..1)."""
    extras = document.get("extras")
    if not isinstance(extras, dict) or not isinstance(extras.get("targetRanges"), dict):
        return None
    ranges = {}
    for name, bounds in extras["targetRanges"].items():
        if name in names and isinstance(bounds, list) and len(bounds) == 2:
            ranges[name] = tuple(float(b) for b in bounds)
    return ranges


# -- writing ---------------------------------------------------------------------------------


class _BinaryBuilder:
    def __init__(self):
        self.chunks: list[bytes] = []
        self.length = 0
        self.views: list[dict] = []
        self.accessors: list[dict] = []

    def view(self, data: bytes, target: int | None = None) -> int:
        padding = (-self.length) % 4
        if padding:
            self.chunks.append(b"\0" * padding)
            self.length += padding
        view = {"buffer": 0, "byteOffset": self.length, "byteLength": len(data)}
        if target is not None:
            view["target"] = target
        self.chunks.append(data)
        self.length += len(data)
        self.views.append(view)
        return len(self.views) - 1

    def accessor(
        self, values: np.ndarray, *, target: int | None = ARRAY_BUFFER, bounds=False
    ) -> int:
        values = np.ascontiguousarray(values)
        kind = {np.dtype("<f4"): 5126, np.dtype("<u2"): 5123, np.dtype("<u4"): 5125}[values.dtype]
        width = 1 if values.ndim == 1 else values.shape[1]
        spec = {
            "bufferView": self.view(values.tobytes(), target),
            "componentType": kind,
            "count": len(values),
            "type": {1: "SCALAR", 3: "VEC3"}[width],
        }
        if bounds:
            spec["min"] = values.min(axis=0).tolist()
            spec["max"] = values.max(axis=0).tolist()
        self.accessors.append(spec)
        return len(self.accessors) - 1

    def delta_accessor(self, delta: np.ndarray) -> int:
        """A VEC3 float accessor, sparse where that is smaller (only the moved vertices)."""
        delta = delta.astype("<f4")
        moved = np.flatnonzero(np.abs(delta).max(axis=1) > 0)
        index_type = np.dtype("<u2") if len(delta) <= 65535 else np.dtype("<u4")
        sparse_bytes = moved.size * (index_type.itemsize + 12)
        spec_bounds = {"min": delta.min(axis=0).tolist(), "max": delta.max(axis=0).tolist()}
        if moved.size and sparse_bytes < delta.nbytes:
            spec = {
                "componentType": 5126,
                "count": len(delta),
                "type": "VEC3",
                "sparse": {
                    "count": int(moved.size),
                    "indices": {
                        "bufferView": self.view(moved.astype(index_type).tobytes()),
                        "componentType": 5123 if index_type.itemsize == 2 else 5125,
                    },
                    "values": {"bufferView": self.view(delta[moved].tobytes())},
                },
                **spec_bounds,
            }
            self.accessors.append(spec)
            return len(self.accessors) - 1
        index = self.accessor(delta)
        self.accessors[index].update(spec_bounds)
        return index

    def blob(self) -> bytes:
        return b"".join(self.chunks) + b"\0" * ((-self.length) % 4)


def glb_bytes(model: BlendshapeModel, *, pose=None) -> bytes:
    """The model as GLB.  A model read from glTF is written from a copy of its document, which
    keeps everything else in it (see :mod:`blendatten_core.io.gltf_source`); with ``pose``, the
    meshes' weights are the pose.  Any other model: one mesh per part, morph targets on the
    parts they move, and with ``pose`` the posed face as static geometry with no targets."""
    if isinstance(model.origin, GltfOrigin):
        return source_glb_bytes(model, model.origin, pose=pose)
    return rebuilt_glb_bytes(model, pose=pose)


def rebuilt_glb_bytes(model: BlendshapeModel, *, pose=None) -> bytes:
    """The model as a GLB of its own: one mesh per part, morph targets on the parts they move
    (with ``pose``, the posed face as static geometry with no targets)."""
    from .. import __version__

    positions = model.neutral if pose is None else model.blend(pose)
    normals = model.normals
    if normals is None or pose is not None:
        normals = vertex_normals(positions, model.faces)
    faces = model.faces if model.faces is not None else np.zeros((0, 3), np.int64)
    D = model.delta_rows
    N = None if model.normal_deltas is None or pose is not None else model.normal_deltas.tocsr()
    builder = _BinaryBuilder()
    meshes, nodes = [], []
    for part in model.parts:
        start, stop = part.vertex_start, part.vertex_stop
        attributes = {
            "POSITION": builder.accessor(positions[start:stop].astype("<f4"), bounds=True),
            "NORMAL": builder.accessor(normals[start:stop].astype("<f4")),
        }
        own = faces[part.face_start : part.face_stop] - start
        # A part without triangles is points: TRIANGLES without indices would invent faces.
        primitive: dict[str, Any] = {
            "attributes": attributes,
            "mode": TRIANGLES if len(own) else POINTS,
        }
        if len(own):
            index_type = "<u2" if part.vertex_count <= 65535 else "<u4"
            primitive["indices"] = builder.accessor(
                own.ravel().astype(index_type), target=ELEMENT_ARRAY_BUFFER
            )
        mesh: dict[str, Any] = {"name": part.name, "primitives": [primitive]}
        if pose is None:
            block = D[3 * start : 3 * stop]
            moved = np.flatnonzero(np.diff(block.tocsc().indptr) > 0)
            if moved.size:
                targets = []
                for k in moved:
                    target = {
                        "POSITION": builder.delta_accessor(block[:, k].toarray().reshape(-1, 3))
                    }
                    if N is not None:
                        normal = N[3 * start : 3 * stop, k].toarray().reshape(-1, 3)
                        target["NORMAL"] = builder.delta_accessor(normal)
                    targets.append(target)
                primitive["targets"] = targets
                mesh["weights"] = [float(model.default_weights[k]) for k in moved]
                mesh["extras"] = {"targetNames": [model.names[k] for k in moved]}
        meshes.append(mesh)
        nodes.append({"name": part.name, "mesh": len(meshes) - 1})
    document: dict[str, Any] = {
        "asset": {"version": "2.0", "generator": f"blendatten {__version__}"},
        "scene": 0,
        "scenes": [{"nodes": list(range(len(nodes)))}],
        "nodes": nodes,
        "meshes": meshes,
        "accessors": builder.accessors,
        "bufferViews": builder.views,
    }
    if pose is None:
        document["extras"] = slider_extras(model)
    binary = builder.blob()
    if binary:
        document["buffers"] = [{"byteLength": len(binary)}]
    text = json.dumps(document, separators=(",", ":")).encode("utf-8")
    text += b" " * ((-len(text)) % 4)
    chunks = struct.pack("<II", len(text), CHUNK_JSON) + text
    if binary:
        chunks += struct.pack("<II", len(binary), CHUNK_BIN) + binary
    return struct.pack("<III", GLB_MAGIC, 2, 12 + len(chunks)) + chunks


def write_glb(path: str | Path, model: BlendshapeModel, *, pose=None) -> None:
    data = glb_bytes(model, pose=pose)
    write_atomic(path, lambda file: file.write(data), binary=True)
