"""Writing a glTF source back as GLB: a copy of the user's document, not a rebuild.

A model read from glTF remembers its document (:class:`GltfOrigin`).  Converting it to GLB, or
exporting a pose of it as GLB, starts from a copy of that document and keeps everything
blendatten does not edit: skins, materials, textures and images, the node tree, animations,
cameras, extensions, extras, and each mesh's own full list of targets and names (targets that
move nothing included), so other glTF tools see the rig as it was.  What changes:

* every buffer becomes the one binary chunk of the GLB (external ``.bin`` files and data URIs
  embedded, each buffer's views moved by the buffer's new offset), and images referenced by URI
  become buffer views with their MIME type, so the GLB stands alone;
* the root ``extras`` gain ``targetNames`` (blendatten's slider order) and ``targetRanges``
  (slider ranges that are not 0..1), next to whatever extras the file had;
* a posed export sets each mesh's ``weights`` (and a node's, where the node overrides them) to
  the pose: every viewer shows the pose, and the rig stays a rig.

External files are read through the reader's sandbox (regular files inside the model's folder).
"""

from __future__ import annotations

import base64
import copy
import json
import struct
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import InputError
from ..tolerances import LIMITS
from .files import read_file

#: Buffers start at multiples of this in the merged chunk, so every accessor keeps its alignment.
BUFFER_ALIGNMENT = 16
IMAGE_TYPES = {".png": "image/png", ".jpg": "image/jpeg", ".jpeg": "image/jpeg",
               ".webp": "image/webp", ".ktx2": "image/ktx2"}  # fmt: skip


@dataclass(frozen=True)
class GltfOrigin:
    """The glTF document a model was read from."""

    path: Path
    document: dict  # as parsed; never modified
    reader: Any  # gltf._Reader: the document's buffers, read once, through the sandbox
    #: mesh index -> the slider name of each of its targets, in the mesh's order
    mesh_targets: dict[int, tuple[str, ...]]


@dataclass(frozen=True)
class BakedAnimation:
    """An animation to write into the document: ``weights`` ((frames, m), the model's sliders)
    at ``times`` ((frames,) seconds), keyed at every frame, LINEAR."""

    name: str
    times: np.ndarray
    weights: np.ndarray


def source_glb_bytes(
    model, origin: GltfOrigin, *, pose=None, animation: BakedAnimation | None = None
) -> bytes:
    """The GLB of ``origin``'s document, with ``model``'s slider order and ranges (and ``pose``,
    weights of the model's targets, as every mesh's weights; ``animation`` added, or replacing
    the document's animation of that name)."""
    from .gltf import CHUNK_BIN, CHUNK_JSON, GLB_MAGIC, _MalformedError

    document = copy.deepcopy(origin.document)
    try:
        blob = _merged_buffers(document, origin)
    except _MalformedError as error:
        raise InputError(origin.path, str(error)) from None
    if pose is not None:
        _set_pose(document, model, origin, model.check_weights(pose, what="the pose"))
    if animation is not None:
        _set_animation(document, blob, model, origin, animation)
    _set_slider_extras(document, model)
    text = json.dumps(document, separators=(",", ":")).encode("utf-8")
    text += b" " * ((-len(text)) % 4)
    chunks = struct.pack("<II", len(text), CHUNK_JSON) + text
    if blob:
        blob += b"\0" * ((-len(blob)) % 4)
        chunks += struct.pack("<II", len(blob), CHUNK_BIN) + bytes(blob)
    return struct.pack("<III", GLB_MAGIC, 2, 12 + len(chunks)) + chunks


def _merged_buffers(document: dict, origin: GltfOrigin) -> bytearray:
    """One buffer out of all of them, and the images inside it; ``document`` is updated.  Parts
    of the document the reader did not need (views nothing uses, images) are checked here."""
    from .gltf import _fail, _int

    blob = bytearray()
    starts = []
    for index in range(len(_list(document, "buffers"))):
        data = origin.reader.buffer(index)  # checked: an object, its uri, byteLength, the bytes
        data = data[: _int(document["buffers"][index].get("byteLength"), "byteLength", 1)]
        blob += b"\0" * ((-len(blob)) % BUFFER_ALIGNMENT)
        starts.append(len(blob))
        blob += data
    views = _list(document, "bufferViews")
    for number, view in enumerate(views):
        if not isinstance(view, dict):
            _fail(f"bufferViews[{number}] must be an object")
        buffer = _int(view.get("buffer"), f"bufferViews[{number}].buffer")
        if buffer >= len(starts):
            _fail(f"bufferViews[{number}].buffer {buffer} is out of range")
        offset = _int(view.get("byteOffset", 0), f"bufferViews[{number}].byteOffset")
        view["byteOffset"] = offset + starts[buffer]
        view["buffer"] = 0
    for number, image in enumerate(_list(document, "images")):
        if not isinstance(image, dict) or not isinstance(image.get("uri"), str):
            continue
        data, mime = _image_bytes(image, origin, number)
        blob += b"\0" * ((-len(blob)) % 4)
        views.append({"buffer": 0, "byteOffset": len(blob), "byteLength": len(data)})
        blob += data
        del image["uri"]
        image["bufferView"] = len(views) - 1
        image["mimeType"] = mime
    if views:
        document["bufferViews"] = views
    if blob:
        document["buffers"] = [{"byteLength": len(blob)}]
    else:
        document.pop("buffers", None)
    return blob


def _list(document: dict, key: str) -> list:
    from .gltf import _fail

    value = document.get(key)
    if value is None:
        return []
    if not isinstance(value, list):
        _fail(f"{key} must be a list")
    return value


def _image_bytes(image: dict, origin: GltfOrigin, number: int) -> tuple[bytes, str]:
    from .gltf import _fail

    uri = image["uri"]
    what = f"images[{number}]"
    if uri.startswith("data:"):
        header, _, payload = uri.partition(",")
        if len(payload) > 4 * (LIMITS.max_file_bytes // 3) + 4:
            _fail(f"{what} has a data URI larger than the size limit")
        try:
            data = base64.b64decode(payload, validate=True)
        except ValueError:
            _fail(f"{what} has a malformed data URI")
        mime = header[5:].split(";")[0] or image.get("mimeType")
        return data, mime if isinstance(mime, str) and mime else "image/png"
    file = origin.reader.external_file(uri, what)
    try:
        data = read_file(file, "an image")
    except InputError as error:
        _fail(f"{what} ({file.name}): {error.problem}")
    mime = image.get("mimeType")
    if not isinstance(mime, str) or not mime:
        mime = IMAGE_TYPES.get(file.suffix.lower())
    if mime is None:
        _fail(f"{what} ({file.name}): unknown image type; give it a mimeType")
    return data, mime


def _set_pose(document: dict, model, origin: GltfOrigin, pose: np.ndarray) -> None:
    meshes = document.get("meshes") or []
    weights_of = {}
    for index, names in origin.mesh_targets.items():
        if names:
            weights_of[index] = [float(pose[model.target_index(name)]) for name in names]
            meshes[index]["weights"] = weights_of[index]
    for node in document.get("nodes") or []:
        mesh = node.get("mesh") if isinstance(node, dict) else None
        if isinstance(mesh, int) and "weights" in node and mesh in weights_of:
            node["weights"] = weights_of[mesh]


def _set_animation(document: dict, blob: bytearray, model, origin, animation) -> None:
    """Append ``animation``'s keys to the merged buffer and the animation to the document: one
    weights channel for every node whose mesh has targets, one output per such mesh."""
    times = np.asarray(animation.times, dtype=np.float32)
    weights = np.asarray(animation.weights, dtype=np.float64)
    views = document.setdefault("bufferViews", [])
    accessors = document.setdefault("accessors", [])

    def accessor(values: np.ndarray, **bounds) -> int:
        data = np.ascontiguousarray(values, dtype="<f4").tobytes()
        blob.extend(b"\0" * ((-len(blob)) % 4))
        views.append({"buffer": 0, "byteOffset": len(blob), "byteLength": len(data)})
        blob.extend(data)
        accessors.append({"bufferView": len(views) - 1, "componentType": 5126,
                          "count": int(values.size), "type": "SCALAR", **bounds})  # fmt: skip
        return len(accessors) - 1

    keys = accessor(times, min=[float(times.min())], max=[float(times.max())])
    samplers, channels, output_of = [], [], {}
    for node_index, node in enumerate(document.get("nodes") or []):
        mesh = node.get("mesh") if isinstance(node, dict) else None
        names = origin.mesh_targets.get(mesh) if isinstance(mesh, int) else None
        if not names:
            continue
        if mesh not in output_of:
            columns = [model.target_index(name) for name in names]
            output_of[mesh] = len(samplers)
            values = weights[:, columns].reshape(-1)
            samplers.append({"input": keys, "interpolation": "LINEAR", "output": accessor(values)})
        channels.append(
            {"sampler": output_of[mesh], "target": {"node": node_index, "path": "weights"}}
        )
    document["buffers"] = [{"byteLength": len(blob)}]
    entry = {"name": animation.name, "channels": channels, "samplers": samplers}
    animations = document.setdefault("animations", [])
    for index, existing in enumerate(animations):
        if isinstance(existing, dict) and existing.get("name") == animation.name:
            animations[index] = entry
            return
    animations.append(entry)


def slider_extras(model) -> dict:
    """The root extras blendatten writes: every slider in order (empty targets included, which
    no mesh carries) and the ranges that are not 0..1."""
    extras: dict[str, Any] = {"targetNames": list(model.names)}
    ranges = {
        name: model.ranges[k].tolist()
        for k, name in enumerate(model.names)
        if (model.ranges[k] != (0.0, 1.0)).any()
    }
    if ranges:
        extras["targetRanges"] = ranges
    return extras


def _set_slider_extras(document: dict, model) -> None:
    extras = document.get("extras")
    if extras is None:
        extras = document["extras"] = {}
    if not isinstance(extras, dict):
        return  # the file's own extras are not an object: leave them as they are
    extras.pop("targetRanges", None)
    extras.update(slider_extras(model))
