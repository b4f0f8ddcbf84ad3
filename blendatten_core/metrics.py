"""What a person reads about a correction, measured one way everywhere it is shown (CLI lines,
JSON, captions, panels): the largest motion of a held point, in true millimetres where shown, per
vertex over its held axes; how many sliders a correction moves; a solve's metrics as the JSON
outputs write them.  Other measures (root sum of squares over coordinates, the objective) keep
names of their own (:class:`blendatten_core.solver.SolveMetrics`).
"""

from __future__ import annotations

import numpy as np

from .model import BlendshapeModel
from .selection import Selection

#: A slider counts as changed by a correction when it moves by more than this.
SLIDER_CHANGE = 0.01
#: A target is local to a drag when its largest motion lies this near the dragged vertices.
LOCAL_RADIUS_MM = 20.0
#: ... "its largest": within this share of it (a symmetric target peaks on both sides).
LOCAL_PEAK_SHARE = 0.9


def sliders_changed(w_slider: np.ndarray, applied: np.ndarray) -> int:
    """How many sliders a correction changes by more than :data:`SLIDER_CHANGE`."""
    return int((np.abs(np.asarray(applied) - np.asarray(w_slider)) > SLIDER_CHANGE).sum())


def metrics_record(model: BlendshapeModel, metrics, w_slider, applied) -> dict[str, float]:
    """A solve's metrics as the JSON outputs write them: lengths in millimetres; the selected
    motion (the furthest held vertex's), then the root sums of squares over the held
    coordinates, plain and weighted (what a soft selection's solve minimises)."""
    mm = model.to_mm
    return {
        "selected_motion_before_mm": float(mm(metrics.selected_motion_before)),
        "selected_motion_after_mm": float(mm(metrics.selected_motion_after)),
        "selected_motion_removed": metrics.selected_motion_removed,
        "selected_rss_before_mm": float(mm(metrics.selected_rss_before)),
        "selected_rss_after_mm": float(mm(metrics.selected_rss_after)),
        "weighted_selected_rss_before_mm": float(mm(metrics.weighted_selected_rss_before)),
        "weighted_selected_rss_after_mm": float(mm(metrics.weighted_selected_rss_after)),
        "unselected_deviation": metrics.unselected_deviation,
        "sliders_changed": sliders_changed(w_slider, applied),
    }


def largest_vertex_motion(coordinates: np.ndarray, motion: np.ndarray) -> np.ndarray:
    """How far the furthest vertex moves over its selected coordinates: ``motion`` (..., k)
    moves the sorted ``coordinates`` (k,) (a Selection's); returns (...), 0 where none is
    selected.  O(k) per row."""
    motion = np.asarray(motion, dtype=np.float64)
    if not coordinates.size:
        return np.zeros(motion.shape[:-1])
    vertex = coordinates // 3
    starts = np.flatnonzero(np.r_[True, vertex[1:] != vertex[:-1]])
    return np.sqrt(np.add.reduceat(motion**2, starts, axis=-1).max(axis=-1))


def held_motion(selection: Selection, reference: np.ndarray, positions: np.ndarray) -> float:
    """The largest motion of a selected vertex along its held axes from ``reference`` to
    ``positions``, in model units: what attenuation keeps small."""
    coordinates = selection.coordinates
    moved = positions.reshape(-1)[coordinates] - reference.reshape(-1)[coordinates]
    return float(largest_vertex_motion(coordinates, moved))


def free_motion(selection: Selection, reference: np.ndarray, positions: np.ndarray) -> float:
    """The largest motion of the selected vertices along the axes *not* held (0 when every
    axis is held), in model units."""
    held = selection.axis_mask(len(positions))[selection.vertices]
    moved = (positions - reference)[selection.vertices]
    return float(np.linalg.norm(np.where(held, 0.0, moved), axis=1).max())


#: Frames whose held motion is measured at once (bounds the (frames, k) products).
_MOTION_BLOCK = 4096


def largest_held_motion(
    model: BlendshapeModel, selection: Selection, moves, *, rows: np.ndarray | None = None
) -> np.ndarray:
    """(frames,) how far the furthest held vertex moves along its held axes for each row of
    ``moves`` ((frames, m) slider moves; or (m,)), in model units: the figure a clip's summary
    reports, O(frames k m).  ``rows``: the selection's rows of D ((k, m)), when at hand."""
    moves = np.atleast_2d(np.asarray(moves, dtype=np.float64))
    coordinates = selection.coordinates
    out = np.zeros(len(moves))
    if not coordinates.size or not moves.size:
        return out
    if rows is None:
        rows = model.selected_rows(coordinates)  # (k, m)
    for start in range(0, len(moves), _MOTION_BLOCK):
        motion = moves[start : start + _MOTION_BLOCK] @ rows.T  # (block, k)
        out[start : start + _MOTION_BLOCK] = largest_vertex_motion(coordinates, motion)
    return out


def selection_influence(model, selection) -> np.ndarray:
    """(m,) how far each slider at weight 1 moves the selected vertex it moves most, counting
    only the held axes of each vertex (model units)."""
    rows = model.selected_rows(selection.coordinates)  # (k, m)
    vertex = selection.coordinates // 3
    slots = np.searchsorted(np.unique(vertex), vertex)
    squared = np.zeros((slots.max(initial=-1) + 1, model.n_targets))
    np.add.at(squared, slots, rows**2)
    return np.sqrt(squared.max(axis=0, initial=0.0))


def target_overlap(model) -> np.ndarray:
    """(m, m) normalised dot products of the targets' deltas (cosines; 0 for empty targets)."""
    gram = model.gram
    norms = np.sqrt(np.maximum(np.diag(gram), 0.0))
    scale = np.outer(norms, norms)
    return np.divide(gram, scale, out=np.zeros_like(gram), where=scale > 0)


def within_radius(model: BlendshapeModel, vertices, radius_mm: float = LOCAL_RADIUS_MM):
    """(n,) bool: the vertices within ``radius_mm`` (true millimetres) of any of ``vertices``,
    on the neutral."""
    points = model.neutral
    radius = model.from_mm(radius_mm)
    near = np.zeros(model.n_vertices, dtype=bool)
    for vertex in np.asarray(vertices, dtype=np.int64).ravel():
        near |= np.linalg.norm(points - points[vertex], axis=1) <= radius
    return near


def drag_locality(model: BlendshapeModel, vertices, change: np.ndarray) -> float:
    """The share of a drag's slider change (its L1 mass) carried by targets whose largest
    motion lies within :data:`LOCAL_RADIUS_MM` of the dragged ``vertices`` (reaches
    :data:`LOCAL_PEAK_SHARE` of it there): 1 when the drag moves only the region's own targets.
    1 for no change."""
    magnitude = np.abs(np.asarray(change, dtype=np.float64))
    total = float(magnitude.sum())
    if total == 0.0:
        return 1.0
    motion = model.vertex_motion
    largest = motion.max(axis=0).toarray().ravel()
    nearby = motion[within_radius(model, vertices)].max(axis=0).toarray().ravel()
    local = (largest > 0.0) & (nearby >= LOCAL_PEAK_SHARE * largest)
    return float(magnitude[local].sum() / total)
