"""The scripting API of blendatten inside Blender: hold points of a mesh object while its shape
keys move, and drag points so that the keys follow (``blendatten_core``'s solvers).

The object keeps the *requested* values (``obj.blendatten.requested``, one item per shape key:
saved in the .blend and keyframable) and the shape keys' own ``value`` s are the *applied* ones,
which this module writes: renders and exports see the corrected pose.  Not engaged, they are
equal; engaged, the applied values are the correction of the requested ones that keeps the held
coordinates where the pose at engage put them (the paper's attenuation, with its ``a``).

Call :func:`blendatten_app.blender.register` first.  Lengths are the object's local units.
"""

from __future__ import annotations

from collections import OrderedDict
from collections.abc import Iterable, Mapping

import numpy as np

from blendatten_core import AttenuationSolver, Selection
from blendatten_core.manipulation import DragTarget, ManipulationSettings, ManipulationSolver
from blendatten_core.solver import FEW_SLIDERS, FREE_ALL, FREE_USED, default_alpha

from .rig import RigError, key_names, model_of

#: Which keys a correction may change (``engage``'s ``free``).
FREE_CHOICES = (FREE_ALL, FREE_USED)
#: Blender's hard limits of a shape key's value.
VALUE_LIMIT = 10.0
#: Corrections kept per object (a clip scrubbed back solves nothing).
KEPT_SOLVES = 4096
HELD = "blendatten_held"  # id-properties: the held coordinates and their weights,
HELD_WEIGHTS = "blendatten_held_weights"
REFERENCE = "blendatten_reference"  # and the applied values at engage


class _Rig:
    """What is kept per object: its model, solver and corrections, while its keys stay."""

    def __init__(self, obj):
        self.signature = _signature(obj)
        self.model = model_of(obj)
        self.solver = AttenuationSolver(self.model)
        self.solved: OrderedDict[bytes, np.ndarray] = OrderedDict()


_rigs: dict[int, _Rig] = {}
_writing = False  # this module is setting requested values: their update callback waits


def requested_changed(item, context) -> None:
    """A requested value changed in the UI (the property's update callback): apply it."""
    if _writing:
        return
    obj = item.id_data
    try:
        apply(obj)
    except RigError as error:
        obj.blendatten.engaged = False
        print(f"blendatten: {error}; disengaged")


def rig(obj) -> _Rig:
    """The object's kept model and solver, made again when its keys changed."""
    kept = _rigs.get(obj.as_pointer())
    if kept is None or kept.signature != _signature(obj):
        kept = _rigs[obj.as_pointer()] = _Rig(obj)
    return kept


def forget(obj=None) -> None:
    """Drop what is kept for ``obj`` (all objects: None), after its mesh was edited."""
    if obj is None:
        _rigs.clear()
    else:
        _rigs.pop(obj.as_pointer(), None)


def set_held(obj, selection: Selection) -> Selection:
    """Hold exactly ``selection`` (coordinates and soft weights; empty: nothing)."""
    try:
        selection.check(rig(obj).model.n_vertices)
    except ValueError as error:
        raise RigError(f"{obj.name}: {error}") from None
    obj[HELD] = selection.coordinates.tolist()
    obj[HELD_WEIGHTS] = selection.weights.tolist()
    if obj.blendatten.engaged:
        if not selection:
            release(obj)
        else:
            apply(obj)
    return selection


def hold(obj, vertices: Iterable[int], axes: str = "xyz", weights=None) -> Selection:
    """Hold ``axes`` of ``vertices`` (replacing what was held), with soft ``weights`` (one per
    vertex, in (0, 1]; default 1).  Engaged, the correction holds them from the next move."""
    model = rig(obj).model
    vertices = np.asarray(list(vertices), dtype=np.int64)
    if vertices.size and (vertices.min() < 0 or vertices.max() >= model.n_vertices):
        bad = int(vertices[(vertices < 0) | (vertices >= model.n_vertices)][0])
        raise RigError(f"{obj.name}: vertex {bad} is out of range (0..{model.n_vertices - 1})")
    selection = Selection.from_vertices(vertices, axes)
    if weights is not None:
        per_vertex = dict(zip(vertices.tolist(), np.asarray(weights, dtype=float), strict=True))
        selection = Selection(
            selection.coordinates, [per_vertex[c // 3] for c in selection.coordinates.tolist()]
        )
    del model
    return set_held(obj, selection)


def held(obj) -> Selection:
    """What is held (empty: nothing)."""
    if HELD not in obj:
        return Selection()
    return Selection(list(obj[HELD]), list(obj[HELD_WEIGHTS]))


def engage(obj, alpha: float | None = None, bounds: bool = True, free: str = "all",
           few_sliders: bool = False) -> None:  # fmt: skip
    """Hold the held points from the pose the keys show now (the reference): later requested
    values are corrected.  ``alpha``: the trade-off (None: the unselected-to-selected ratio,
    following the held set); ``bounds``: keep the keys within their slider ranges; ``free``:
    which keys the correction may change, "all" or "used" (away from 0 in the requested values
    or the reference); ``few_sliders``: prefer corrections that change few keys."""
    if free not in FREE_CHOICES:
        raise RigError(f"{obj.name}: free must be one of {', '.join(FREE_CHOICES)}, got {free!r}")
    kept = rig(obj)
    selection = held(obj)
    if not selection:
        raise RigError(f"{obj.name}: hold some vertices before engaging")
    if alpha is not None and not alpha >= 0.0:
        raise RigError(f"{obj.name}: a must be >= 0, got {alpha}")
    state = obj.blendatten
    values = _values(obj, kept.model.names)
    _sync_requested(obj, kept.model.names, values if not state.engaged else None)
    obj[REFERENCE] = values.tolist()
    state.alpha = 0.0 if alpha is None else float(alpha)
    state.alpha_set = alpha is not None
    state.bounds = bool(bounds)
    state.free = free.upper()
    state.few_sliders = bool(few_sliders)
    state.engaged = True
    apply(obj)


def release(obj) -> None:
    """Stop correcting: the applied values become the requested ones."""
    names = rig(obj).model.names
    state = obj.blendatten
    if state.engaged:
        _sync_requested(obj, names, _values(obj, names))
    state.engaged = False
    if REFERENCE in obj:
        del obj[REFERENCE]


def set_requested(obj, values: Mapping[str, float]) -> None:
    """Ask for these key values (by name; the others stay); corrected at once while engaged."""
    names = rig(obj).model.names
    _sync_requested(obj, names)
    items = {item.name: item for item in obj.blendatten.requested}
    for name, value in values.items():
        if name not in items:
            raise RigError(f"{obj.name}: no shape key named {name!r}")
        if not np.isfinite(value):
            raise RigError(f"{obj.name}: the value of {name} must be finite, got {value}")
    global _writing
    _writing = True  # one apply for them all, not one per item (their update callback)
    try:
        for name, value in values.items():
            items[name].value = float(value)
    finally:
        _writing = False
    apply(obj)


def requested(obj) -> dict[str, float]:
    """The requested values, by key name."""
    _sync_requested(obj, rig(obj).model.names)
    return {item.name: float(item.value) for item in obj.blendatten.requested}


def applied(obj) -> dict[str, float]:
    """The keys' own values: what Blender shows and renders."""
    names = rig(obj).model.names
    return dict(zip(names, _values(obj, names).tolist(), strict=True))


def alpha(obj) -> float:
    """The ``a`` in force: the one set at engage, else the unselected-to-selected ratio."""
    state = obj.blendatten
    if state.alpha_set:
        return float(state.alpha)
    selection = held(obj)
    return default_alpha(rig(obj).model, selection) if selection else 0.0


def keyframe(obj, frame: int) -> None:
    """Key the requested values at ``frame`` (the animation the correction follows)."""
    _sync_requested(obj, rig(obj).model.names)
    for index in range(len(obj.blendatten.requested)):
        obj.keyframe_insert(f"blendatten.requested[{index}].value", frame=frame,
                            group="blendatten requested")  # fmt: skip


def correct_action(obj, scene, frames) -> int:
    """Key the corrected (applied) values of every shape key at each of ``frames`` on the keys'
    own action (each frame set, so the requested animation is the frame's); the scene returns
    to its frame.  Returns how many keys were keyed."""
    keys = obj.data.shape_keys
    names = rig(obj).model.names
    here = scene.frame_current
    try:
        for frame in frames:
            scene.frame_set(frame)
            apply(obj)
            for name in names:
                keys.keyframe_insert(f'key_blocks["{name}"].value', frame=frame,
                                     group="blendatten corrected")  # fmt: skip
    finally:
        scene.frame_set(here)
    return len(names)


def manipulate(obj, drags: Mapping[int, tuple[float, float, float]], pins: Iterable[int] = ()):
    """Move each dragged vertex by its displacement (local units) from the pose shown: the
    requested values follow as ``blendatten manipulate`` finds them, pins staying and, while
    engaged, the held points held.  Returns the solve's result
    (:class:`~blendatten_core.manipulation.ManipulationResult`)."""
    session = DragSession(obj, list(drags), pins)
    result = session.move({int(v): d for v, d in drags.items()})
    session.finish()
    return result


class DragSession:
    """One drag of ``vertices`` of ``obj`` (the modal operator's, or :func:`manipulate`'s): each
    :meth:`move` solves from the pose at the start, so the pose depends on where the cursor is,
    not on its path; :meth:`cancel` puts the requested values back, :meth:`finish` keeps the
    last move's (engaged, its pose becomes the reference: the drag held the points itself)."""

    def __init__(self, obj, vertices: Iterable[int], pins: Iterable[int] = ()):
        kept = rig(obj)
        self.obj, self.model = obj, kept.model
        state = obj.blendatten
        self.vertices = [int(v) for v in vertices]
        n = self.model.n_vertices
        for vertex in [*self.vertices, *pins]:
            if not 0 <= int(vertex) < n:
                raise RigError(f"{obj.name}: vertex {vertex} is out of range (0..{n - 1})")
        self.start = _values(obj, self.model.names)  # the applied pose: what the view shows
        _sync_requested(obj, self.model.names)
        self.requested_before = np.array([item.value for item in state.requested])
        self.reference_before = list(obj[REFERENCE]) if state.engaged else None
        settings = ManipulationSettings(
            pins=tuple(int(p) for p in pins if int(p) not in self.vertices),
            held=held(obj) if state.engaged else Selection(),
            alpha=float(state.alpha) if state.alpha_set else None,
            bounds=state.bounds if state.engaged else True,
        )
        self.solver = ManipulationSolver(self.model, settings)
        self.result = None

    def move(self, displacements: Mapping[int, tuple[float, float, float]], directions=None):
        """Ask each dragged vertex to move by its displacement from the start (local units;
        ``directions``: the orthonormal directions that count, all three by default) and pose
        the requested values as the solve finds them."""
        targets = []
        for vertex, displacement in displacements.items():
            if directions is None:
                targets.append(DragTarget.along(int(vertex), tuple(map(float, displacement))))
            else:
                along = tuple(tuple(map(float, d)) for d in directions)
                targets.append(DragTarget(int(vertex), tuple(map(float, displacement)), along))
        try:
            self.result = self.solver.solve(self.start, targets)
        except ValueError as error:
            raise RigError(f"{self.obj.name}: {error}") from None
        _sync_requested(self.obj, self.model.names, self.result.weights)
        if self.obj.blendatten.engaged:
            self.obj[REFERENCE] = self.result.weights.tolist()
        apply(self.obj)
        return self.result

    def cancel(self) -> None:
        """The pose before the drag, requested and applied."""
        obj = self.obj
        _sync_requested(obj, self.model.names, self.requested_before)
        if self.reference_before is not None:
            obj[REFERENCE] = self.reference_before
        apply(obj)

    def finish(self):
        """The drag is over: its last move stays.  Returns it."""
        return self.result


def apply(obj) -> np.ndarray:
    """Write the applied values: the correction of the requested ones while engaged (kept per
    requested values, so a clip played again solves nothing), else the requested ones."""
    kept = rig(obj)
    model, state = kept.model, obj.blendatten
    _sync_requested(obj, model.names)
    wanted = np.array([item.value for item in state.requested], dtype=np.float64)
    if state.engaged:
        reference = np.asarray(obj.get(REFERENCE, ()), dtype=np.float64)
        selection = held(obj)
        if reference.shape != (model.n_targets,) or not selection:
            state.engaged = False  # nothing half applied: the keys keep the requested values
            _write_values(obj, model.names, wanted)
            why = "a shape key was added or removed" if selection else "nothing is held"
            raise RigError(f"{obj.name}: {why} while engaged; disengaged (engage again)")
        alpha_value = float(state.alpha) if state.alpha_set else None
        options = dict(alpha=alpha_value, bounds=state.bounds, free=state.free.lower(),
                       sparse=FEW_SLIDERS if state.few_sliders else 0.0)  # fmt: skip
        key = b"".join((
            wanted.tobytes(), reference.tobytes(), selection.coordinates.tobytes(),
            selection.weights.tobytes(), repr(sorted(options.items())).encode(),
        ))  # fmt: skip
        weights = kept.solved.get(key)
        if weights is None:
            kept.solver.configure(selection=selection, **options)
            weights = kept.solver.solve(wanted, reference).weights
            kept.solved[key] = weights
            if len(kept.solved) > KEPT_SOLVES:
                kept.solved.popitem(last=False)
        else:
            kept.solved.move_to_end(key)
    else:
        weights = wanted
    _write_values(obj, model.names, weights)
    return weights


def _sync_requested(obj, names, values=None) -> None:
    """The requested collection with one item per key, in the keys' order (new keys at their
    values); ``values``: set them all.  The items' update callback waits meanwhile."""
    global _writing
    collection = obj.blendatten.requested
    rebuild = [item.name for item in collection] != list(names)
    if not rebuild and values is None:
        return
    _writing = True
    try:
        if rebuild:
            old = {item.name: item.value for item in collection}
            current = _values(obj, names)
            collection.clear()
            for name, value in zip(names, current, strict=True):
                item = collection.add()
                item.name = name
                item.value = old.get(name, float(value))
        if values is not None:
            for item, value in zip(collection, values, strict=True):
                item.value = float(value)
    finally:
        _writing = False


def _values(obj, names) -> np.ndarray:
    """The keys' values in the model's order (one read of every key's value)."""
    blocks = obj.data.shape_keys.key_blocks
    every = np.empty(len(blocks), dtype=np.float32)
    blocks.foreach_get("value", every)
    return every[_positions(blocks, names)].astype(np.float64)


def _write_values(obj, names, weights) -> None:
    """Each key's value; a range that does not hold it is widened (within Blender's -10..10),
    as unbounded corrections may leave 0..1.  One write of all values (and of the ranges, when
    one widens)."""
    blocks = obj.data.shape_keys.key_blocks
    positions = _positions(blocks, names)
    count = len(blocks)
    values, low, high = (np.empty(count, dtype=np.float32) for _ in range(3))
    blocks.foreach_get("value", values)
    blocks.foreach_get("slider_min", low)
    blocks.foreach_get("slider_max", high)
    wanted = np.clip(np.asarray(weights, dtype=np.float64), -VALUE_LIMIT, VALUE_LIMIT)
    wanted = wanted.astype(np.float32)
    if np.any(wanted < low[positions]) or np.any(wanted > high[positions]):
        low[positions] = np.minimum(low[positions], wanted)
        high[positions] = np.maximum(high[positions], wanted)
        blocks.foreach_set("slider_min", low)
        blocks.foreach_set("slider_max", high)
    if not np.array_equal(values[positions], wanted):
        values[positions] = wanted
        blocks.foreach_set("value", values)


def _positions(blocks, names) -> np.ndarray:
    """Where each of ``names`` is among the key blocks."""
    index = {name: position for position, name in enumerate(blocks.keys())}
    return np.array([index[name] for name in names], dtype=np.int64)


def _signature(obj) -> tuple:
    """What the kept model depends on: the keys (names, relations, mutes, groups) and the
    vertex count.  The slider ranges are the model's as first read (a correction widens the
    keys' own); editing a key's shape or range keeps the signature: call :func:`forget`."""
    keys = obj.data.shape_keys
    blocks = tuple(
        (b.name, b.relative_key.name, b.mute, b.vertex_group) for b in keys.key_blocks
    ) if keys is not None else ()  # fmt: skip
    return len(obj.data.vertices), blocks, keys is not None and keys.use_relative


__all__ = [
    "DragSession", "RigError", "alpha", "applied", "apply", "correct_action", "engage", "forget",
    "held",
    "hold", "key_names", "keyframe", "manipulate", "release", "requested", "rig", "set_held",
    "set_requested",
]  # fmt: skip
