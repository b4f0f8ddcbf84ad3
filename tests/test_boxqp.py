"""The box- and L1-constrained QP against an enumeration of its faces and the KKT conditions."""

import itertools

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from reference import subgradient_violation

from blendatten_core.boxqp import HI, LO, NEG, POS, ZERO, Box, QuadraticFaces, solve_box_qp


def objective(H, g, lam, x):
    return float(0.5 * x @ H @ x + g @ x + lam * np.abs(x).sum())


def kkt_violation(H, g, lower, upper, lam, x) -> float:
    """How far ``x`` is from optimal, relative to the problem's scale: from H, g, the bounds and
    lam alone, independent of the solver."""
    size = max(1.0, float(np.abs(x).max(initial=0.0)))
    scale = np.abs(g).max(initial=0.0) + lam + np.abs(H).max(initial=0.0) * size
    return subgradient_violation(H @ x + g, x, lower, upper, lam) / scale


def enumerated_optimum(H, g, lower, upper, lam) -> float:
    """The least objective over the stationary points of every face (exact for tiny problems)."""
    size = g.size
    box = Box(lower, upper, lam)
    choices = []
    for i in range(size):
        options = []
        if box.locked[i]:
            options = [LO]
        else:
            if np.isfinite(lower[i]):
                options.append(LO)
            if np.isfinite(upper[i]):
                options.append(HI)
            if box.kink[i]:
                options += [ZERO, NEG, POS]
            else:
                options.append(int(box.single[i]))
        choices.append(options)
    best = np.inf
    for combination in itertools.product(*choices):
        state = np.array(combination, dtype=np.int8)
        held = state <= HI
        b = box.held_values(state)
        sigma = box.slopes(state)
        x = b.copy()
        F = ~held
        if F.any():
            A = H[np.ix_(F, F)]
            r = -(g + sigma)[F] - H[np.ix_(F, held)] @ b[held]
            solution, *_ = np.linalg.lstsq(A, r, rcond=1e-12)
            if np.abs(A @ solution - r).max() > 1e-9 * (1 + np.abs(r).max()):
                continue  # no stationary point on this face
            x[F] = solution
        low, high = box.segments(state)
        if np.all(x[F] >= low[F] - 1e-12) and np.all(x[F] <= high[F] + 1e-12):
            best = min(best, objective(H, g, lam, np.clip(x, lower, upper)))
    return best


@st.composite
def problems(draw, max_size=4):
    """Normal equations of a random rig, with duplicate, dependent and empty columns."""
    seed = draw(st.integers(0, 2**32 - 1))
    rng = np.random.default_rng(seed)
    size = draw(st.integers(1, max_size))
    rows = draw(st.integers(1, 8))
    D = rng.normal(size=(rows, size)) * 10.0 ** rng.uniform(-2, 2)
    for k in range(1, size):
        kind = draw(st.sampled_from(["plain", "plain", "duplicate", "dependent", "empty"]))
        if kind == "duplicate":
            D[:, k] = D[:, rng.integers(0, k)]
        elif kind == "dependent":
            D[:, k] = rng.normal() * D[:, rng.integers(0, k)] + rng.normal() * D[:, 0]
        elif kind == "empty":
            D[:, k] = 0.0
    H = D.T @ D
    g = D.T @ rng.normal(size=rows)  # in the range of H, as the solver's always is
    bounded = draw(st.booleans())
    if bounded:
        lower = -rng.uniform(0.0, 1.5, size) * (rng.random(size) < 0.7)
        upper = lower + rng.uniform(0.0, 2.0, size) * (rng.random(size) < 0.9)
        upper[rng.random(size) < 0.2] = rng.uniform(-1.0, -0.1)  # a slider above its range
        lower = np.minimum(lower, upper)
    else:
        lower, upper = np.full(size, -np.inf), np.full(size, np.inf)
    locked = rng.random(size) < 0.15
    lower[locked] = upper[locked] = 0.0
    strength = draw(st.sampled_from([0.0, 0.0, 0.05, 0.3, 0.9, 1.5]))
    lam = strength * float(np.abs(g).max())
    return H, g, lower, upper, lam


@given(problems(), st.sampled_from([40, 1]))
def test_optimal_and_no_worse_than_any_face(problem, max_pdas):
    """With the default and with the primal method taking over after one primal-dual step."""
    H, g, lower, upper, lam = problem
    if lam == 0 and not np.isfinite(lower).all():
        return  # the unconstrained case belongs to the modal solver
    result = solve_box_qp(QuadraticFaces(H), g, Box(lower, upper, lam), max_pdas=max_pdas)
    x = result.x
    assert np.all(x >= lower) and np.all(x <= upper)
    assert np.array_equal(x[lower == upper], lower[lower == upper])
    assert kkt_violation(H, g, lower, upper, lam, x) < 1e-9
    best = enumerated_optimum(H, g, lower, upper, lam)
    scale = abs(best) + np.abs(g).max() * max(1.0, np.abs(x).max()) + 1e-300
    assert objective(H, g, lam, x) <= best + 1e-10 * scale


@given(problems(max_size=9), st.data())
def test_warm_starts_follow_a_sequence_of_problems(problem, data):
    """A drag: the linear term and the bounds move smoothly, with jumps; every warm-started solve
    is optimal and as good as a cold one."""
    H, g, lower, upper, lam = problem
    rng = np.random.default_rng(data.draw(st.integers(0, 2**32 - 1)))
    faces = QuadraticFaces(H)
    state = None
    direction = H @ rng.normal(size=g.size)
    shift = rng.normal(size=g.size) * 0.1
    shift[lower == upper] = 0.0
    for step in range(25):
        t = step / 8.0 if step % 9 else rng.uniform(-3, 3)  # every ninth frame jumps
        g_t = g + t * direction
        box = Box(lower + t * shift, upper + t * shift, lam * (1 + 0.1 * np.sin(t)))
        warm = solve_box_qp(faces, g_t, box, state=state)
        state = warm.state
        if lam == 0 and not np.isfinite(lower).all():
            continue
        assert kkt_violation(H, g_t, box.lower, box.upper, box.lam, warm.x) < 1e-9
        cold = solve_box_qp(QuadraticFaces(H), g_t, box)
        scale = np.abs(g_t).max() * max(1.0, np.abs(cold.x).max()) + 1e-300
        assert objective(H, g_t, box.lam, warm.x) <= objective(H, g_t, box.lam, cold.x) + (
            1e-10 * scale
        )


def test_nonsingular_answers_are_unique_and_warm_equals_cold(rng):
    D = rng.normal(size=(30, 12))
    H, faces = D.T @ D, QuadraticFaces(D.T @ D)
    lower, upper = np.full(12, -0.2), np.full(12, 0.3)
    state = None
    for t in np.linspace(0.0, 3.0, 40):
        g = D.T @ (np.sin(t + np.arange(30)) * 2.0)
        for lam in (0.0, 0.2 * np.abs(g).max()):
            warm = solve_box_qp(faces, g, Box(lower, upper, lam), state=state)
            cold = solve_box_qp(QuadraticFaces(H), g, Box(lower, upper, lam))
            np.testing.assert_allclose(warm.x, cold.x, atol=1e-11)
            state = warm.state


def counted_face_solutions(monkeypatch, faces: QuadraticFaces) -> list[bool]:
    """A list that grows by one for each face that ``faces`` solves (not steps to)."""
    solved = []
    face_solution = QuadraticFaces._face_solution
    monkeypatch.setattr(
        QuadraticFaces, "_face_solution",
        lambda self, *args: solved.append(self is faces) or face_solution(self, *args),
    )  # fmt: skip
    return solved


@pytest.mark.parametrize("lam", [0.0, 0.3])
@pytest.mark.parametrize("duplicate", [False, True], ids=["nonsingular", "duplicate-column"])
def test_a_drag_along_a_line_steps_along_its_face_as_exactly_as_it_solves(
    rng, monkeypatch, lam, duplicate
):
    """The data moving along a line (a slider dragged: the linear term and one bound move, in
    proportion) while the same variables stay held: the answers equal cold solves, and most
    frames step along the face's line instead of solving it (no pass over the factor)."""
    D = rng.normal(size=(40, 14))
    if duplicate:
        D[:, 9] = D[:, 4]  # singular: the ridge and its refinement
    H = D.T @ D
    faces = QuadraticFaces(H)
    solved = counted_face_solutions(monkeypatch, faces)
    g0, direction = D.T @ rng.normal(size=40), D.T @ rng.normal(size=40) * 0.05
    lower, upper = np.full(14, -0.3), np.full(14, 0.4)
    shift = np.zeros(14)
    shift[2] = -0.01  # the dragged slider's range moves with it
    state, frames = None, 120
    unstepped, unstepped_state = QuadraticFaces(H), None  # the same drag, every face solved
    unstepped.kept_lines = 0  # no line kept: every face solved
    for t in np.linspace(0.0, 1.0, frames):
        g, box = g0 + t * direction, Box(lower + t * shift, upper + t * shift, lam)
        warm = solve_box_qp(faces, g, box, state=state)
        state = warm.state
        assert kkt_violation(H, g, box.lower, box.upper, lam, warm.x) < 1e-9
        # A singular problem's minimisers are many: the drag's are those of the same drag
        # solved face by face (no drift along the null space), a cold solve's may be others.
        reference = solve_box_qp(unstepped, g, box, state=unstepped_state)
        unstepped_state = reference.state
        np.testing.assert_allclose(warm.x, reference.x, atol=1e-11)
        if not duplicate:
            np.testing.assert_allclose(warm.x, solve_box_qp(QuadraticFaces(H), g, box).x,
                                       atol=1e-11)  # fmt: skip
    if not duplicate:
        assert sum(solved) < frames // 3


def test_a_drag_back_and_forth_meets_its_states_again_on_their_lines(rng, monkeypatch):
    """A drag that changes the active set as it goes, then comes back over the same data: the
    way back finds each state's line kept and steps along it, and every answer is a cold one."""
    D = rng.normal(size=(60, 16))
    H = D.T @ D
    faces = QuadraticFaces(H)
    solved = counted_face_solutions(monkeypatch, faces)
    g0, direction = D.T @ rng.normal(size=60), D.T @ rng.normal(size=60)
    box = Box(np.full(16, -0.2), np.full(16, 0.2))
    sweep = np.linspace(0.0, 1.0, 60)
    state, states, counts = None, set(), []
    for values in (sweep, sweep[::-1]):
        before = sum(solved)
        for t in values:
            g = g0 + t * direction
            warm = solve_box_qp(faces, g, box, state=state)
            state = warm.state
            states.add(state.tobytes())
            np.testing.assert_allclose(warm.x, solve_box_qp(QuadraticFaces(H), g, box).x,
                                       atol=1e-11)  # fmt: skip
        counts.append(sum(solved) - before)
    assert len(states) >= 4  # the drag crossed several active sets
    assert counts[1] < counts[0] / 3  # the way back stepped along the lines kept


def test_large_problem_with_many_held_variables_matches_a_cold_solve(rng):
    """Far more variables than the base may differ by: rebases and Schur updates both happen."""
    m = 160
    D = rng.normal(size=(400, m)) * (rng.random((400, m)) < 0.2)
    D[:, 7] = D[:, 3]  # one duplicate
    H = D.T @ D
    faces = QuadraticFaces(H)
    state = None
    for t in range(12):
        g = D.T @ rng.normal(size=400) * (1 + t)
        box = Box(np.zeros(m) - (t % 3) * 0.1, np.ones(m), 0.0)
        warm = solve_box_qp(faces, g, box, state=state)
        state = warm.state
        assert kkt_violation(H, g, box.lower, box.upper, 0.0, warm.x) < 1e-9
    assert faces.factorisations >= 2


def test_trivial_answers():
    H = np.zeros((3, 3))
    g = np.zeros(3)
    result = solve_box_qp(QuadraticFaces(H), g, Box(np.array([-1.0, 0.5, -2.0]), np.ones(3)))
    np.testing.assert_array_equal(result.x, [0.0, 0.5, 0.0])  # the least change in range
    D = np.eye(3)
    g = np.array([1.0, -2.0, 0.5])
    # An L1 weight at least the steepest slope: nothing moves.
    x = solve_box_qp(QuadraticFaces(D), g, Box(-np.ones(3), np.ones(3), 2.0)).x
    np.testing.assert_array_equal(x, 0.0)
    # Separable: soft thresholding, then the box.
    x = solve_box_qp(QuadraticFaces(D), g, Box(-np.ones(3), np.full(3, 0.5), 0.75)).x
    np.testing.assert_allclose(x, [-0.25, 0.5, 0.0], atol=1e-14)
    assert solve_box_qp(QuadraticFaces(np.zeros((0, 0))), np.zeros(0), Box([], [])).x.size == 0


def test_bad_boxes():
    with pytest.raises(ValueError, match="empty box"):
        Box(np.array([1.0]), np.array([0.0]))
    with pytest.raises(ValueError, match="L1"):
        Box(np.zeros(1), np.ones(1), -1.0)


def test_warm_states_from_another_box_are_made_valid():
    box = Box(np.array([0.0, -1.0, -np.inf, 0.0]), np.array([1.0, 1.0, np.inf, 0.0]), 0.5)
    state = box.sanitise(np.array([ZERO, HI, LO, POS], dtype=np.int8))
    assert list(state) == [LO, HI, NEG, LO]
    assert list(Box(np.array([-1.0]), np.array([1.0])).sanitise(np.array([NEG]))) == [POS]
