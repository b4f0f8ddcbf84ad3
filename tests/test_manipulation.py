"""Direct manipulation: the drag solver against dense stacked least squares and lsq_linear, its
degenerate cases, its holds and pins, and what a drag on the embedded face does."""

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from reference import (
    box_kkt_violation,
    dense_manipulation,
    drag_prior_costs,
    manipulation_system,
    random_model,
    rigs,
    with_ranges,
)

import blendatten_core.manipulation as manipulation_module
from blendatten_core import BlendshapeModel, Selection
from blendatten_core.examples import most_moved_vertices
from blendatten_core.manipulation import (
    PIN_WEIGHT,
    DragTarget,
    ManipulationSettings,
    ManipulationSolver,
)
from blendatten_core.resources import default_model

EXACT = 1e-8


def random_directions(rng, kind: str) -> tuple:
    if kind == "xyz":
        return DragTarget.along(0, (0, 0, 0)).directions
    q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    return tuple(map(tuple, q.T[: 2 if kind == "plane" else 1]))


@st.composite
def drag_problems(draw):
    """A random rig (duplicate, dependent, empty targets among them), one to three drags, up to
    two pins and maybe a held selection with its a."""
    model, selection, w_start, _ = draw(rigs())
    seed = draw(st.integers(0, 2**32 - 1))
    rng = np.random.default_rng(seed)
    n = model.n_vertices
    count = draw(st.integers(1, min(3, n)))
    vertices = rng.choice(n, size=count, replace=False)
    scale = float(np.abs(model.deltas.data).max(initial=1.0))
    drags = [
        DragTarget(
            int(v),
            tuple(rng.normal(size=3) * scale),
            random_directions(rng, draw(st.sampled_from(["xyz", "plane", "line"]))),
        )
        for v in vertices
    ]
    others = np.setdiff1d(np.arange(n), vertices)
    pins = tuple(
        int(v)
        for v in rng.choice(others, size=draw(st.integers(0, min(2, others.size))), replace=False)
    )
    held = selection if draw(st.booleans()) else Selection()
    alpha = 10.0 ** draw(st.floats(-3.0, 3.0))
    prior = draw(st.sampled_from(PRIOR_CHOICES))
    return model, w_start, drags, pins, held, alpha, prior


#: (locality, cost of a slider in use): the default, Lewis and Anjyo's plain one, a strong
#: locality alone, in-use sliders alone
PRIOR_CHOICES = ((1.0, 0.5), (0.0, 1.0), (2.0, 1.0), (0.0, 0.25))


def prior_terms(model, w_start, drags, prior) -> tuple[dict, dict]:
    """The settings' and the dense reference's terms for a drawn prior."""
    locality, used_cost = prior
    costs = drag_prior_costs(model, drags, w_start, locality, used_cost) if drags else None
    return dict(locality=locality, used_cost=used_cost), dict(costs=costs)


def x_error(x, expected) -> float:
    return float(np.abs(x - expected).max() / max(1.0, np.abs(expected).max()))


@given(drag_problems())
def test_unbounded_drag_matches_dense_stacked_least_squares(problem):
    model, w_start, drags, pins, held, alpha, prior = problem
    settings, reference = prior_terms(model, w_start, drags, prior)
    solver = ManipulationSolver(
        model, ManipulationSettings(pins=pins, held=held, alpha=alpha, bounds=False, **settings)
    )
    result = solver.solve(w_start, drags)
    expected = dense_manipulation(
        model, w_start, drags, pins=pins, held=held, alpha=alpha, **reference
    )
    assert x_error(result.change, expected) < EXACT
    assert np.array_equal(result.weights, w_start + result.change)


@given(drag_problems(), st.booleans())
def test_bounded_drag_matches_scipy_lsq_linear(problem, lock):
    model, w_start, drags, pins, held, alpha, prior = problem
    model = with_ranges(model, model.n_targets)
    ranges = model.ranges
    w_start = np.clip(w_start, ranges[:, 0], ranges[:, 1])
    locked = frozenset({0}) if lock else frozenset()
    chosen, reference = prior_terms(model, w_start, drags, prior)
    settings = ManipulationSettings(pins=pins, held=held, alpha=alpha, locked=locked, **chosen)
    result = ManipulationSolver(model, settings).solve(w_start, drags)
    assert result.converged
    w = result.weights
    assert np.all(w >= ranges[:, 0]) and np.all(w <= ranges[:, 1])
    lower, upper = ranges[:, 0] - w_start, ranges[:, 1] - w_start
    if lock:
        lower[0] = upper[0] = 0.0
        assert w[0] == w_start[0]
    terms = dict(pins=pins, held=held, alpha=alpha, **reference)
    A, b = manipulation_system(model, drags, **terms)
    x = result.change
    assert box_kkt_violation(A, b, x, lower, upper) < 1e-9
    expected = dense_manipulation(model, w_start, drags, lower=lower, upper=upper, **terms)

    def cost(x):
        with np.errstate(under="ignore"):  # lsq_linear's answer may hold tiny values
            return float(np.sum((A @ x - b) ** 2))

    assert cost(x) <= cost(expected) * (1 + 1e-9) + 1e-15
    # With mu > 0 the cost is strongly convex: for any feasible y, cost(y) - cost(x*) >=
    # mu |y - x*|^2 at the optimum x*.  BVLS stops short now and then on rows of very
    # different weights; its distance from our answer is bounded by its extra cost.
    m = model.n_targets
    mu = float(np.diag(A[-m:, -m:]).min() ** 2)  # the stacked system ends with sqrt(mu costs)
    extra = max(cost(expected) - cost(x), 0.0) + 1e-12 * cost(x)
    distance = float(np.linalg.norm(x - expected))
    assert distance <= np.sqrt(extra / mu) + 1e-6 * (1.0 + np.abs(x).max())


def test_a_drag_is_free_of_the_rigs_units(rng):
    """The same rig in metres and in centimetres, dragged the same physical distance, gives
    the same weights: the regulariser is relative to the drag's own rows."""
    model = random_model(rng, n=30, m=8)
    centimetres = BlendshapeModel(model.neutral * 100, model.deltas * 100, model.names)
    w0 = np.full(8, 0.3)
    for bounds in (False, True):
        settings = ManipulationSettings(pins=(4,), bounds=bounds)
        metres = ManipulationSolver(model, settings).solve(w0, [DragTarget.along(2, (0.3, 0, 0))])
        scaled = ManipulationSolver(centimetres, settings).solve(
            w0, [DragTarget.along(2, (30.0, 0, 0))]
        )
        np.testing.assert_allclose(scaled.weights, metres.weights, rtol=1e-9, atol=1e-12)
        assert scaled.reach_errors[0] == pytest.approx(100 * metres.reach_errors[0], rel=1e-6)


def test_a_drag_no_target_can_follow_changes_nothing(rng):
    deltas = rng.normal(size=(4, 10, 3))
    deltas[:, 7] = 0.0  # no target moves vertex 7
    model = BlendshapeModel(rng.normal(size=(10, 3)), deltas, list("abcd"))
    w0 = np.array([0.1, 0.2, 0.3, 0.4])
    for bounds in (False, True):
        solver = ManipulationSolver(model, ManipulationSettings(pins=(2,), bounds=bounds))
        result = solver.solve(w0, [DragTarget.along(7, (1.0, -2.0, 0.5))])
        assert np.array_equal(result.weights, w0)
        assert result.reach_errors[0] == pytest.approx(np.sqrt(1 + 4 + 0.25))
        assert result.sliders_changed == 0


def test_a_pin_on_a_vertex_no_target_moves_changes_nothing(rng):
    deltas = rng.normal(size=(5, 12, 3))
    deltas[:, 3] = 0.0
    model = BlendshapeModel(rng.normal(size=(12, 3)), deltas, list("abcde"))
    drags = [DragTarget.along(6, (0.4, 0.1, -0.2))]
    w0 = np.zeros(5)
    free = ManipulationSolver(model, ManipulationSettings(bounds=False)).solve(w0, drags)
    pinned = ManipulationSolver(model, ManipulationSettings(pins=(3,), bounds=False))
    result = pinned.solve(w0, drags)
    np.testing.assert_allclose(result.weights, free.weights, rtol=1e-12, atol=1e-14)
    assert result.pin_motion == 0.0


def test_duplicate_targets_share_a_drag_and_empty_ones_stay(rng):
    deltas = rng.normal(size=(4, 15, 3))
    deltas[2] = deltas[0]  # a duplicate
    deltas[3] = 0.0  # an empty target
    model = BlendshapeModel(rng.normal(size=(15, 3)), deltas, list("abcd"))
    result = ManipulationSolver(model, ManipulationSettings(bounds=False)).solve(
        np.zeros(4), [DragTarget.along(5, tuple(deltas[0, 5] * 0.8))]
    )
    assert result.change[0] == pytest.approx(result.change[2], rel=1e-10)
    assert result.change[3] == 0.0


def test_a_pin_stays_while_the_drag_moves_its_neighbours(rng):
    model = random_model(rng, n=20, m=12)
    drags = [DragTarget.along(0, (0.5, 0.5, 0.0))]
    free = ManipulationSolver(model, ManipulationSettings(bounds=False)).solve(np.zeros(12), drags)
    moved = float(np.linalg.norm(model.selected_rows(3 * 9 + np.arange(3)) @ free.change))
    pinned = ManipulationSolver(model, ManipulationSettings(pins=(9,), bounds=False))
    result = pinned.solve(np.zeros(12), drags)
    assert result.pin_motion < 10 / PIN_WEIGHT * moved
    assert result.reach_errors[0] < 0.05  # twelve targets have room for the pin and the drag


def test_the_hold_keeps_the_held_coordinates(rng):
    """With a large a the held vertices barely move, and ``compare`` reports what they would
    have done without the hold; a = 0 is the plain drag."""
    model = random_model(rng, n=30, m=10)
    held = Selection.from_vertices([11, 12], "xyz")
    drags = [DragTarget.along(1, (0.4, -0.3, 0.2))]
    plain = ManipulationSolver(model, ManipulationSettings(bounds=False)).solve(np.zeros(10), drags)
    for alpha, limit in ((1e4, 0.01), (None, 1.0)):
        settings = ManipulationSettings(held=held, alpha=alpha, bounds=False)
        result = ManipulationSolver(model, settings).solve(np.zeros(10), drags, compare=True)
        unheld = max(
            np.linalg.norm(model.selected_rows(3 * v + np.arange(3)) @ plain.change)
            for v in (11, 12)
        )
        assert result.held_motion_unheld == pytest.approx(unheld, rel=1e-12)
        assert result.held_motion < limit * unheld
    zero = ManipulationSolver(model, ManipulationSettings(held=held, alpha=0.0, bounds=False))
    np.testing.assert_allclose(
        zero.solve(np.zeros(10), drags).weights, plain.weights, rtol=1e-12, atol=1e-14
    )


def test_an_impossible_drag_gives_the_nearest_pose_within_the_ranges(rng):
    model = random_model(rng, n=25, m=6)
    far = [DragTarget.along(3, (1e5, -1e5, 1e5))]
    result = ManipulationSolver(model).solve(np.zeros(6), far)
    assert result.converged
    assert np.all(result.weights >= 0.0) and np.all(result.weights <= 1.0)
    unbounded = ManipulationSolver(model, ManipulationSettings(bounds=False))
    big = unbounded.solve(np.zeros(6), far)
    assert np.all(np.isfinite(big.weights))
    rows = unbounded._rows
    assert np.abs(big.change).max() <= np.linalg.norm(rows.right_hand_side(far)) / (
        2 * np.sqrt(rows.mu)
    )


def test_a_drag_follows_the_cursor_like_cold_solves(rng):
    """Move after move (warm-started), the same weights as a fresh solver per move."""
    model = with_ranges(random_model(rng, n=30, m=20), 3)
    w0 = np.clip(np.zeros(20), model.ranges[:, 0], model.ranges[:, 1])
    held = Selection.from_vertices([5, 6], "y")
    settings = ManipulationSettings(pins=(8,), held=held)
    live = ManipulationSolver(model, settings)
    right, up = (1.0, 0.0, 0.0), (0.0, 1.0, 0.0)
    for step in range(12):
        drags = [DragTarget.in_plane(2, (0.2 * step, -0.1 * step, 0.0), right, up)]
        moved = live.solve(w0, drags)
        cold = ManipulationSolver(model, settings).solve(w0, drags)
        np.testing.assert_allclose(moved.weights, cold.weights, rtol=1e-9, atol=1e-11)


def test_locked_sliders_do_not_follow(rng):
    model = random_model(rng, n=20, m=6)
    settings = ManipulationSettings(locked=frozenset({1, 4}), bounds=False)
    result = ManipulationSolver(model, settings).solve(
        np.full(6, 0.5), [DragTarget.along(0, (1.0, 0.0, 0.0))]
    )
    assert result.weights[1] == 0.5 and result.weights[4] == 0.5
    assert np.count_nonzero(result.change) == 4


def test_each_move_never_touches_the_rows_of_d(rng, monkeypatch):
    """Once a drag's rows are gathered, mouse moves use only them (R x m), never D."""
    model = random_model(rng, n=40, m=8)
    solver = ManipulationSolver(model, ManipulationSettings(pins=(3,)))
    drags = [DragTarget.along(1, (0.1, 0.0, 0.0))]
    solver.solve(np.zeros(8), drags)

    class Untouchable:
        def __getattr__(self, name):
            raise AssertionError(f"a mouse move touched D ({name})")

    monkeypatch.setattr(model, "_deltas", Untouchable())
    monkeypatch.setitem(model.__dict__, "delta_rows", Untouchable())
    built = []
    original = manipulation_module._Rows.__init__
    monkeypatch.setattr(
        manipulation_module._Rows, "__init__", lambda *a: built.append(1) or original(*a)
    )
    for step in range(1, 6):
        solver.solve(np.zeros(8), [DragTarget.along(1, (0.1 * step, 0.05, 0.0))])
    assert built == []


def test_bad_drag_input(rng):
    model = random_model(rng, n=10, m=3)
    solver = ManipulationSolver(model)
    with pytest.raises(ValueError, match="dragged vertex 10 is out of range"):
        solver.solve(np.zeros(3), [DragTarget.along(10, (0, 0, 0))])
    with pytest.raises(ValueError, match="orthonormal"):
        solver.solve(np.zeros(3), [DragTarget(1, (0, 0, 0), ((1.0, 1.0, 0.0),))])
    with pytest.raises(ValueError, match="not a finite 3-vector"):
        solver.solve(np.zeros(3), [DragTarget.along(1, (np.nan, 0, 0))])
    with pytest.raises(ValueError, match="shape"):
        solver.solve(np.zeros(4), [DragTarget.along(1, (0, 0, 0))])
    with pytest.raises(ValueError, match="pinned vertex -1"):
        solver.configure(ManipulationSettings(pins=(-1,)))
    with pytest.raises(ValueError, match="a must be >= 0"):
        ManipulationSettings(alpha=-1.0)
    with pytest.raises(ValueError, match="regularisation"):
        ManipulationSettings(regularisation=0.0)


def test_no_drag_changes_nothing(rng):
    model = random_model(rng, n=10, m=3)
    result = ManipulationSolver(model, ManipulationSettings(pins=(2,))).solve(np.full(3, 0.2), [])
    assert np.array_equal(result.weights, np.full(3, 0.2))
    assert result.reach_errors == ()


@pytest.fixture(scope="module")
def face():
    return default_model()


def test_dragging_the_mouth_corner_up_raises_the_smile(face):
    """The embedded face, from the front: the left mouth corner dragged 5 mm up in the view
    plane reaches within 0.5 mm, with the left smile among the sliders that rise."""
    corner = int(most_moved_vertices(face, "mouthSmileLeft", 1)[0])
    solver = ManipulationSolver(face)
    drag = DragTarget.in_plane(corner, (0.0, 0.005, 0.0), (1.0, 0.0, 0.0), (0.0, 1.0, 0.0))
    result = solver.solve(np.zeros(face.n_targets), [drag])
    assert result.reach_errors[0] < 0.0005
    assert result.reached[0][1] == pytest.approx(0.005, abs=0.0005)
    smile = face.target_index("mouthSmileLeft")
    assert result.change[smile] > 0.1
    assert np.all(result.weights >= 0.0) and np.all(result.weights <= 1.0)


def test_holding_the_eyelid_keeps_it_while_the_mouth_is_dragged(face):
    corner = int(most_moved_vertices(face, "mouthSmileLeft", 1)[0])
    eyelid = Selection.from_vertices(most_moved_vertices(face, "eyeBlinkLeft", 6), "xyz")
    drag = DragTarget.in_plane(corner, (0.0, 0.005, 0.0), (1.0, 0.0, 0.0), (0.0, 1.0, 0.0))
    # (the plain prior: the local one raises the smile alone, which leaves the lid as it is)
    plain = ManipulationSettings(held=eyelid, locality=0.0, used_cost=1.0)
    result = ManipulationSolver(face, plain).solve(np.zeros(face.n_targets), [drag], compare=True)
    assert result.held_motion_unheld > 0.0
    assert result.held_motion < 0.1 * result.held_motion_unheld
    assert result.reach_errors[0] < 0.0005


def test_an_infinite_a_holds_as_the_largest_finite_one(rng):
    from blendatten_core.manipulation import ALPHA_LIMIT

    model = random_model(rng, n=30, m=12)
    held = Selection.from_vertices([4, 9])
    drags = [DragTarget.along(2, (0.3, 0.1, -0.2))]
    weights = [
        ManipulationSolver(model, ManipulationSettings(held=held, alpha=a)).solve(
            np.zeros(12), drags
        )
        for a in (np.inf, 1e300, ALPHA_LIMIT)
    ]
    for result in weights[:2]:
        np.testing.assert_allclose(result.weights, weights[2].weights, rtol=0, atol=1e-12)
    with pytest.raises(ValueError, match="a must be >= 0"):
        ManipulationSettings(alpha=np.nan)


def _grid_rig(n: int, m: int, seed: int = 3) -> BlendshapeModel:
    """A rig of smooth bumps over a line of ``n`` vertices, ``m`` targets, sliders in 0..1."""
    rng = np.random.default_rng(seed)
    x = np.linspace(0.0, 1.0, n)
    centres, widths = rng.uniform(0, 1, m), rng.uniform(0.02, 0.1, m)
    squared = ((x[None] - centres[:, None]) / widths[:, None]) ** 2
    profile = np.where(squared < 7.0, np.exp(-np.minimum(squared, 7.0)), 0.0)
    deltas = profile[:, :, None] * rng.normal(size=(m, 1, 3)) * 0.01
    neutral = np.column_stack([x, np.zeros(n), np.zeros(n)])
    return BlendshapeModel(neutral, deltas, [f"t{k}" for k in range(m)],
                           ranges=np.tile([0.0, 1.0], (m, 1)))  # fmt: skip


@pytest.mark.parametrize("bounds", [False, True])
def test_a_drags_work_does_not_grow_with_the_hold(monkeypatch, bounds):
    """Held coordinates enter through m x m products: for 10, 1,000 and 5,000 held vertices a
    drag factorises nothing larger than the sliders, as often, and matches the dense
    reference (issue: a 3,500-vertex hold made each move factorise a 10,500-row system)."""
    import scipy.linalg

    import blendatten_core.boxqp as boxqp_module

    n, m = 6000, 57
    model = _grid_rig(n, m)
    sizes: list[int] = []

    def counted(module, name):
        original = getattr(module, name)

        def factorise(matrix, *args, **kwargs):
            sizes.append(len(matrix))
            return original(matrix, *args, **kwargs)

        return factorise

    monkeypatch.setattr(manipulation_module.scipy.linalg, "cho_factor",
                        counted(scipy.linalg, "cho_factor"))  # fmt: skip
    monkeypatch.setattr(boxqp_module.lapack, "dpotrf", counted(boxqp_module.lapack, "dpotrf"))
    monkeypatch.setattr(manipulation_module.lapack, "dposv", counted(manipulation_module.lapack,
                                                                     "dposv"))  # fmt: skip
    dragged = n // 2 + 7
    counts = {}
    for held_count in (10, 1000, 5000):
        start = n // 2 - held_count // 2
        held = Selection.from_vertices(
            [v for v in range(start, start + held_count + 1) if v != dragged][:held_count], "xyz"
        )
        settings = ManipulationSettings(pins=(5,), held=held, alpha=50.0, bounds=bounds)
        solver = ManipulationSolver(model, settings)
        sizes.clear()
        w0 = np.zeros(m)  # (with ranges, every slider at its lower bound: faces to solve)
        for step in range(1, 13):
            drag = DragTarget.along(dragged, (0.002 * step, 0.003 * np.sin(step), 0.0))
            result = solver.solve(w0, [drag])
        assert max(sizes) <= m, (held_count, max(sizes))
        counts[held_count] = len(sizes)
        terms = dict(pins=(5,), held=held, alpha=50.0,
                     costs=drag_prior_costs(model, [drag], w0))  # fmt: skip
        if bounds:
            expected = dense_manipulation(model, w0, [drag], lower=-w0, upper=1.0 - w0, **terms)
        else:  # (the exact rational reference takes minutes at this size)
            expected = np.linalg.lstsq(*manipulation_system(model, [drag], **terms))[0]
        assert x_error(result.change, expected) < 1e-7
    # Large holds: the drag's one factorisation of the sliders' system, then only the faces
    # the slider ranges make (from every slider at its bound, a few per move at first, about
    # one later): the work of the active sets, which the hold's size does not enter.
    assert counts[1000] <= 6 * 12 and counts[5000] <= 6 * 12, counts


@given(drag_problems(), st.sampled_from([0.02, 0.1, 0.4]), st.booleans())
def test_few_sliders_on_a_drag_is_optimal_for_its_l1_objective(problem, strength, bounds):
    """``sparse`` adds ``lam |x|_1``, ``lam = sparse max |A^T b|``: the answer meets the
    subgradient conditions of ``|A x - b|^2 + 2 lam |x|_1`` on the dense stacked rows."""
    from reference import subgradient_violation

    model, w_start, drags, pins, held, alpha, prior = problem
    if bounds:
        model = with_ranges(model, model.n_targets)
        w_start = np.clip(w_start, model.ranges[:, 0], model.ranges[:, 1])
    chosen, reference = prior_terms(model, w_start, drags, prior)
    settings = ManipulationSettings(pins=pins, held=held, alpha=alpha, bounds=bounds,
                                    sparse=strength, **chosen)  # fmt: skip
    result = ManipulationSolver(model, settings).solve(w_start, drags)
    A, b = manipulation_system(model, drags, pins=pins, held=held, alpha=alpha, **reference)
    lam = strength * float(np.abs(A.T @ b).max(initial=0.0))
    if bounds:
        lower, upper = model.ranges[:, 0] - w_start, model.ranges[:, 1] - w_start
    else:
        lower = upper = None
    x = result.change
    gradient = A.T @ (A @ x - b)
    lo = np.full(x.size, -np.inf) if lower is None else np.minimum(lower, 0.0)
    hi = np.full(x.size, np.inf) if upper is None else np.maximum(upper, 0.0)
    scale = float(np.abs(A.T @ b).max(initial=0.0)) + lam
    scale += float((A**2).sum(axis=0).max(initial=0.0)) * max(1.0, float(np.abs(x).max()))
    assert subgradient_violation(gradient, x, lo, hi, lam) <= 1e-8 * scale


def test_few_sliders_make_a_corner_drag_use_fewer_sliders(face):
    corner = int(most_moved_vertices(face, "mouthSmileLeft", 1)[0])
    drag = [DragTarget.along(corner, (0.0, 0.01, 0.0))]
    w0 = np.zeros(face.n_targets)
    plain = ManipulationSolver(face).solve(w0, drag)
    few = ManipulationSolver(face, ManipulationSettings(sparse=0.05)).solve(w0, drag)
    assert few.sliders_changed < plain.sliders_changed
    assert few.reach_errors[0] < 0.2 * 0.01  # still follows the cursor
