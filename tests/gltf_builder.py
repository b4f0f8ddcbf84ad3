"""A tiny glTF writer for tests: arrays in, a .gltf/.bin pair or a .glb out.

Deliberately independent of blendatten's writer, so that reader tests do not test the writer
against itself.
"""

from __future__ import annotations

import base64
import json
import struct
from pathlib import Path

import numpy as np

KINDS = {np.dtype("<f4"): 5126, np.dtype("<u1"): 5121, np.dtype("<i1"): 5120,
         np.dtype("<u2"): 5123, np.dtype("<i2"): 5122, np.dtype("<u4"): 5125}  # fmt: skip
TYPES = {1: "SCALAR", 2: "VEC2", 3: "VEC3", 4: "VEC4"}


class Builder:
    def __init__(self):
        self.blob = bytearray()
        self.doc = {"asset": {"version": "2.0"}, "accessors": [], "bufferViews": [],
                    "meshes": [], "nodes": [], "scenes": [{"nodes": []}], "scene": 0}  # fmt: skip

    def view(self, data: bytes, stride: int | None = None) -> int:
        self.blob += b"\0" * ((-len(self.blob)) % 4)
        view = {"buffer": 0, "byteOffset": len(self.blob), "byteLength": len(data)}
        if stride:
            view["byteStride"] = stride
        self.blob += data
        self.doc["bufferViews"].append(view)
        return len(self.doc["bufferViews"]) - 1

    def accessor(self, array, dtype="<f4", normalized=False, minmax=True) -> int:
        array = np.asarray(array)
        array = array.reshape(len(array), -1).astype(dtype)
        spec = {"bufferView": self.view(array.tobytes()), "componentType": KINDS[array.dtype],
                "count": len(array), "type": TYPES[array.shape[1]]}  # fmt: skip
        if normalized:
            spec["normalized"] = True
        if minmax:
            spec["min"] = array.min(axis=0).tolist()
            spec["max"] = array.max(axis=0).tolist()
        self.doc["accessors"].append(spec)
        return len(self.doc["accessors"]) - 1

    def interleaved(self, *arrays) -> list[int]:
        """Several float VEC3 arrays of equal length in one strided buffer view."""
        stacked = np.concatenate([np.asarray(a, "<f4") for a in arrays], axis=1)
        view = self.view(stacked.tobytes(), stride=12 * len(arrays))
        indices = []
        for k, a in enumerate(arrays):
            a = np.asarray(a, "<f4")
            self.doc["accessors"].append({"bufferView": view, "byteOffset": 12 * k,
                                          "componentType": 5126, "count": len(a), "type": "VEC3",
                                          "min": a.min(0).tolist(), "max": a.max(0).tolist()})  # fmt: skip
            indices.append(len(self.doc["accessors"]) - 1)
        return indices

    def sparse(self, count: int, rows, values) -> int:
        """A float VEC3 accessor of ``count`` zeros with ``values`` at ``rows``."""
        rows = np.asarray(rows, "<u2")
        values = np.asarray(values, "<f4")
        full = np.zeros((count, 3), np.float32)
        full[rows] = values
        self.doc["accessors"].append({
            "componentType": 5126, "count": count, "type": "VEC3",
            "min": full.min(0).tolist(), "max": full.max(0).tolist(),
            "sparse": {"count": len(rows),
                       "indices": {"bufferView": self.view(rows.tobytes()), "componentType": 5123},
                       "values": {"bufferView": self.view(values.tobytes())}},
        })  # fmt: skip
        return len(self.doc["accessors"]) - 1

    def mesh(self, primitives, names=None, weights=None, name=None) -> int:
        mesh = {"primitives": primitives}
        if names is not None:
            mesh["extras"] = {"targetNames": names}
        if weights is not None:
            mesh["weights"] = weights
        if name:
            mesh["name"] = name
        self.doc["meshes"].append(mesh)
        return len(self.doc["meshes"]) - 1

    def node(self, root=True, **node) -> int:
        self.doc["nodes"].append(node)
        index = len(self.doc["nodes"]) - 1
        if root:
            self.doc["scenes"][0]["nodes"].append(index)
        return index

    def _finish(self) -> dict:
        doc = json.loads(json.dumps(self.doc))
        doc["buffers"] = [{"byteLength": len(self.blob)}]
        return doc

    def write_gltf(self, path: Path, *, embed=False) -> Path:
        doc = self._finish()
        if embed:
            doc["buffers"][0]["uri"] = (
                "data:application/octet-stream;base64,"
                + base64.b64encode(bytes(self.blob)).decode()
            )
        else:
            doc["buffers"][0]["uri"] = path.stem + ".bin"
            path.with_suffix(".bin").write_bytes(bytes(self.blob))
        path.write_text(json.dumps(doc))
        return path

    def glb(self) -> bytes:
        doc = self._finish()
        text = json.dumps(doc).encode()
        text += b" " * ((-len(text)) % 4)
        blob = bytes(self.blob) + b"\0" * ((-len(self.blob)) % 4)
        body = (
            struct.pack("<II", len(text), 0x4E4F534A)
            + text
            + struct.pack("<II", len(blob), 0x004E4942)
            + blob
        )
        return struct.pack("<III", 0x46546C67, 2, 12 + len(body)) + body


def quad(offset=(0.0, 0.0, 0.0)):
    """Four vertices, two triangles."""
    positions = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], float) + offset
    return positions, np.array([0, 1, 2, 0, 2, 3])
