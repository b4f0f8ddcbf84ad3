"""An orbit camera: what the viewport, the offscreen renders and picking share.

Conventions: right-handed world, y up; the embedded face looks down +z, so its left side is +x.
The camera orbits ``target`` at ``distance``; ``yaw`` turns it about the world y axis (0 = in
front, on +z; 90 = on the face's left, +x), ``pitch`` raises it (positive = looking down).  View
space looks down -z.  Matrices are float64 (picking needs the precision), row-major in numpy:
upload them as float32, transposed.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

#: Named views: (yaw, pitch) in degrees.
VIEWS = {
    "front": (0.0, 0.0),
    "left": (90.0, 0.0),
    "right": (-90.0, 0.0),
    "three-quarter": (35.0, 8.0),
}


@dataclass(frozen=True)
class Camera:
    target: tuple[float, float, float] = (0.0, 0.0, 0.0)
    distance: float = 1.0
    yaw: float = 0.0
    pitch: float = 0.0
    fov_y: float = 30.0  # degrees
    aspect: float = 1.0

    @classmethod
    def framing(
        cls, low, high, *, view: str = "front", aspect: float = 1.0, margin: float = 1.1
    ) -> Camera:
        """A camera that shows the box ``low..high`` whole, from a named view."""
        if view not in VIEWS:
            raise ValueError(f"unknown view {view!r}; expected one of {', '.join(VIEWS)}")
        low, high = np.asarray(low, float), np.asarray(high, float)
        centre = (low + high) / 2
        radius = max(float(np.linalg.norm(high - low)) / 2, 1e-9)
        yaw, pitch = VIEWS[view]
        fov_y = 30.0
        # The bounding sphere fits the narrower of the two fields of view.
        half = math.radians(fov_y) / 2
        half = min(half, math.atan(math.tan(half) * aspect))
        distance = margin * radius / math.sin(half)
        return cls(tuple(centre.tolist()), distance, yaw, pitch, fov_y, aspect)

    def with_view(self, view: str) -> Camera:
        yaw, pitch = VIEWS[view]
        return replace(self, yaw=yaw, pitch=pitch)

    @property
    def eye(self) -> np.ndarray:
        yaw, pitch = math.radians(self.yaw), math.radians(self.pitch)
        direction = np.array(
            [math.sin(yaw) * math.cos(pitch), math.sin(pitch), math.cos(yaw) * math.cos(pitch)]
        )
        return np.asarray(self.target) + self.distance * direction

    @property
    def near_far(self) -> tuple[float, float]:
        return self.distance / 100.0, self.distance * 10.0

    def view_matrix(self) -> np.ndarray:
        eye = self.eye
        forward = np.asarray(self.target) - eye
        forward /= np.linalg.norm(forward)
        right = np.cross(forward, [0.0, 1.0, 0.0])
        if np.linalg.norm(right) < 1e-9:  # looking straight up or down
            right = np.array([1.0, 0.0, 0.0])
        right /= np.linalg.norm(right)
        up = np.cross(right, forward)
        matrix = np.eye(4)
        matrix[0, :3], matrix[1, :3], matrix[2, :3] = right, up, -forward
        matrix[:3, 3] = -matrix[:3, :3] @ eye
        return matrix

    def projection_matrix(self) -> np.ndarray:
        near, far = self.near_far
        f = 1.0 / math.tan(math.radians(self.fov_y) / 2)
        matrix = np.zeros((4, 4))
        matrix[0, 0] = f / self.aspect
        matrix[1, 1] = f
        matrix[2, 2] = (far + near) / (near - far)
        matrix[2, 3] = 2 * far * near / (near - far)
        matrix[3, 2] = -1.0
        return matrix

    def ray(self, x: float, y: float, width: int, height: int) -> tuple[np.ndarray, np.ndarray]:
        """World-space origin and unit direction of the ray through pixel (x, y), y down."""
        ndc = np.array([2.0 * x / width - 1.0, 1.0 - 2.0 * y / height])
        f = math.tan(math.radians(self.fov_y) / 2)
        direction_view = np.array([ndc[0] * f * self.aspect, ndc[1] * f, -1.0])
        rotation = self.view_matrix()[:3, :3].T  # view -> world
        direction = rotation @ direction_view
        return self.eye, direction / np.linalg.norm(direction)

    def project(self, points: np.ndarray, width: int, height: int) -> np.ndarray:
        """(k, 2) pixel coordinates (x right, y down) of world points."""
        points = np.asarray(points, dtype=np.float64)
        clip = (self.projection_matrix() @ self.view_matrix()) @ np.c_[
            points, np.ones(len(points))
        ].T
        ndc = clip[:2] / clip[3]
        return np.column_stack([(ndc[0] + 1) * width / 2, (1 - ndc[1]) * height / 2])
