"""Interference cases on the embedded default face, shared by the CLI, the demo and the tests."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .model import BlendshapeModel
from .selection import Selection


@dataclass(frozen=True)
class InterferenceCase:
    """An earlier adjustment (``w_ref``), the points it placed, and later slider moves."""

    title: str
    selection: Selection
    w_ref: np.ndarray
    w_slider: np.ndarray


def largest_motion(selection: Selection, reference: np.ndarray, positions: np.ndarray) -> float:
    """How far the furthest selected vertex moved from ``reference`` to ``positions`` ((n, 3)
    each), in model units."""
    vertices = selection.vertices
    return float(np.linalg.norm(positions[vertices] - reference[vertices], axis=1).max())


def most_moved_vertices(model: BlendshapeModel, target: str, count: int) -> np.ndarray:
    """The ``count`` vertices that ``target`` moves furthest, furthest first."""
    column = model.deltas[:, model.target_index(target)].toarray().reshape(-1, 3)
    return np.argsort(np.linalg.norm(column, axis=1), kind="stable")[::-1][:count]


def eyelid_case(model: BlendshapeModel) -> InterferenceCase:
    """PAPER.md's Fig. 1/3 case: the left upper eyelid placed half closed, then the brow, squint
    and cheek sliders that drag it."""
    placed = {"eyeBlinkLeft": 0.6}
    moves = {"browDownLeft": 1.0, "eyeSquintLeft": 1.0, "cheekSquintLeft": 1.0}
    return InterferenceCase(
        title="eyelid placed (eyeBlinkLeft 0.6), then browDownLeft, eyeSquintLeft, cheekSquintLeft",
        selection=Selection.from_vertices(most_moved_vertices(model, "eyeBlinkLeft", 6)),
        w_ref=model.weight_vector(placed),
        w_slider=model.weight_vector({**placed, **moves}),
    )


def mouth_corners_case(model: BlendshapeModel) -> InterferenceCase:
    """PAPER.md's Fig. 4 case: only the height (y) of the mouth corners held, then a wide smile
    that lifts and stretches them: attenuated, they widen but keep their height."""
    corners = np.concatenate(
        [
            most_moved_vertices(model, "mouthSmileLeft", 3),
            most_moved_vertices(model, "mouthSmileRight", 3),
        ]
    )
    return InterferenceCase(
        title="mouth corners' height held, then mouthSmile and mouthStretch (both sides) at 0.6",
        selection=Selection.from_vertices(corners, "y"),
        w_ref=np.zeros(model.n_targets),
        w_slider=model.weight_vector(
            {
                side: 0.6
                for side in (
                    "mouthSmileLeft",
                    "mouthSmileRight",
                    "mouthStretchLeft",
                    "mouthStretchRight",
                )
            }
        ),
    )
