"""Straightforward dense references for the solver tests (no cleverness, no Gram matrix)."""

from __future__ import annotations

import numpy as np
import scipy.linalg
import scipy.optimize
from hypothesis import strategies as st

from blendatten_core import BlendshapeModel, Selection


def random_model(rng, n=40, m=7, *, names=None, sparsity=0.0, faces=False) -> BlendshapeModel:
    deltas = rng.normal(size=(m, n, 3))
    if sparsity:
        deltas[rng.random(size=(m, n)) < sparsity] = 0.0
    tri = None
    if faces:
        tri = np.array([[i, (i + 1) % n, (i + 2) % n] for i in range(n)])
    return BlendshapeModel(
        rng.normal(size=(n, 3)), deltas, names or [f"t{i}" for i in range(m)], faces=tri
    )


def grid_mesh(side: int, spacing: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """A flat ``side`` x ``side`` grid in the xy plane (row by row, ``spacing`` apart) and its
    triangles, two a square."""
    y, x = np.mgrid[0:side, 0:side].astype(float)
    rest = np.column_stack([x.ravel(), y.ravel(), np.zeros(side * side)]) * spacing
    a = (np.arange(side - 1)[:, None] * side + np.arange(side - 1)).ravel()
    faces = np.concatenate([np.column_stack([a, a + 1, a + side + 1]),
                            np.column_stack([a, a + side + 1, a + side])])  # fmt: skip
    return rest, faces


def selection_weights(model: BlendshapeModel, selection: Selection) -> np.ndarray:
    weights = np.zeros(3 * model.n_vertices)
    weights[selection.coordinates] = selection.weights
    return weights


def stacked_system(model, selection, alpha, dw1, free=None):
    """Rows of the least-squares problem whose solution is the correction on the free sliders.

    Objective: a * sum_i l_i (d_i . dw2)^2 + sum_i (1 - l_i) (d_i . (dw2 - dw1))^2, with
    dw2 = dw1 + E c (E: the free columns).
    """
    D = model.deltas.toarray()
    m = model.n_targets
    free = np.ones(m, dtype=bool) if free is None else free
    lw = selection_weights(model, selection)
    E = np.eye(m)[:, free]
    A = np.vstack([np.sqrt(alpha * lw)[:, None] * D @ E, np.sqrt(1 - lw)[:, None] * D @ E])
    b = np.concatenate([-np.sqrt(alpha * lw) * (D @ dw1), np.zeros(D.shape[0])])
    return A, b, E


def dense_solve(model, selection, alpha, w_slider, w_ref, free=None, bounds=False):
    """Applied weights by a dense least-squares solve (scipy lsq_linear with bounds)."""
    dw1 = w_slider - w_ref
    A, b, E = stacked_system(model, selection, alpha, dw1, free)
    if not bounds:
        c = np.linalg.lstsq(A, b, rcond=1e-11)[0]
    else:
        mask = np.ones(model.n_targets, bool) if free is None else free
        lo = model.ranges[mask, 0] - w_ref[mask] - dw1[mask]
        hi = model.ranges[mask, 1] - w_ref[mask] - dw1[mask]
        with np.errstate(under="ignore"):  # scipy's own line search may underflow, harmlessly
            c = scipy.optimize.lsq_linear(A, b, bounds=(lo, hi), tol=1e-14, max_iter=5000).x
    return w_slider + E @ c


def _split_bounds(lo, hi):
    """Bounds on u, v >= 0 with c = u - v in [lo, hi] (lo <= 0 <= hi, or a side forced)."""
    u = [(max(a, 0.0), max(b, 0.0)) for a, b in zip(lo, hi, strict=True)]
    v = [(max(-b, 0.0), max(-a, 0.0)) for a, b in zip(lo, hi, strict=True)]
    return [(a, None if np.isinf(b) else b) for a, b in u + v]


def dense_solve_few(model, selection, alpha, w_slider, w_ref, strength, free=None, bounds=True):
    """Applied weights for the "prefer few sliders" objective, by a general-purpose optimiser.

    Minimises ``|A c - b|^2 + 2 lam |c|_1`` on the stacked least-squares rows (no Gram matrix),
    ``lam = strength * max |A^T b|`` (the steepest slope at ``c = 0`` over the free sliders), with
    L-BFGS-B on the split ``c = u - v``, ``u, v >= 0`` (and the slider ranges when ``bounds``).
    """
    dw1 = w_slider - w_ref
    A, b, E = stacked_system(model, selection, alpha, dw1, free)
    mask = np.ones(model.n_targets, bool) if free is None else free
    size = int(mask.sum())
    lam = strength * float(np.abs(A.T @ b).max(initial=0.0))
    if bounds:
        lo = model.ranges[mask, 0] - w_slider[mask]
        hi = model.ranges[mask, 1] - w_slider[mask]
    else:
        lo, hi = np.full(size, -np.inf), np.full(size, np.inf)
    scale = float(b @ b) + 1e-300

    def energy(z):
        c = z[:size] - z[size:]
        r = A @ c - b
        gradient = 2.0 * (A.T @ r)
        value = (r @ r + 2.0 * lam * z.sum()) / scale
        return value, np.concatenate([gradient + 2.0 * lam, -gradient + 2.0 * lam]) / scale

    start = np.zeros(2 * size)
    start[:size] = np.clip(0.0, np.maximum(lo, 0.0), np.maximum(hi, 0.0))
    start[size:] = np.clip(0.0, np.maximum(-hi, 0.0), np.maximum(-lo, 0.0))
    with np.errstate(under="ignore"):
        result = scipy.optimize.minimize(
            energy,
            start,
            jac=True,
            method="L-BFGS-B",
            bounds=_split_bounds(lo, hi),
            options={"ftol": 1e-15, "gtol": 1e-14, "maxiter": 50_000, "maxfun": 100_000},
        )
    c = result.x[:size] - result.x[size:]
    return w_slider + E @ c, lam


def stacked_kkt_violation(model, selection, alpha, w, w_slider, w_ref, lam, free=None, bounds=True):
    """How far ``w`` is from optimal for ``|A c - b|^2 + 2 lam |c|_1`` within the ranges: the
    largest violation of the subgradient conditions on the stacked rows, relative to their scale.
    Locked sliders must not have moved at all (else inf)."""
    dw1 = w_slider - w_ref
    A, b, _ = stacked_system(model, selection, alpha, dw1, free)
    mask = np.ones(model.n_targets, bool) if free is None else free
    if not np.array_equal(w[~mask], w_slider[~mask]):
        return np.inf
    c = (w - w_slider)[mask]
    gradient = A.T @ (A @ c - b)  # half the energy's gradient
    if bounds:
        lo = model.ranges[mask, 0] - w_slider[mask]
        hi = model.ranges[mask, 1] - w_slider[mask]
        if np.any(c < lo) or np.any(c > hi):
            return np.inf
    else:
        lo, hi = np.full(c.size, -np.inf), np.full(c.size, np.inf)
    size = max(1.0, float(np.abs(c).max(initial=0.0)))
    column_scale = float((A**2).sum(axis=0).max(initial=0.0))
    scale = float(np.abs(A.T @ b).max(initial=0.0)) + lam + column_scale * size + 1e-300
    return subgradient_violation(gradient, c, lo, hi, lam) / scale


def subgradient_violation(gradient, x, lower, upper, lam) -> float:
    """The largest violation of ``-gradient`` in the subdifferential of ``lam |x_i|`` plus the
    box's indicator at ``x``: ``lam sign(x_i)`` (``[-lam, lam]`` at 0), widened to -inf at a lower
    and to +inf at an upper bound (variables fixed by ``lower == upper`` excepted)."""
    near = 1e-9 * max(1.0, float(np.abs(x).max(initial=0.0)))
    left = np.where(x > near, lam, -lam)
    right = np.where(x < -near, -lam, lam)
    left = np.where(x <= lower + near, -np.inf, left)
    right = np.where(x >= upper - near, np.inf, right)
    violation = np.maximum(left + gradient, -gradient - right)
    violation[lower == upper] = 0.0
    return float(violation.max(initial=0.0))


def dense_solve_infinite_alpha(model, selection, w_slider, w_ref):
    """a = inf: the selected coordinates do not move (S dw2 = 0); the rest as close as possible."""
    D = model.deltas.toarray()
    dw1 = w_slider - w_ref
    S = D[selection.coordinates]
    N = scipy.linalg.null_space(S, rcond=1e-11)
    unselected = np.ones(D.shape[0], dtype=bool)
    unselected[selection.coordinates] = False
    Sbar = D[unselected]
    # Cut singular values relative to D (not to Sbar N, which may be all rounding noise).
    U, sigma, Vt = np.linalg.svd(Sbar @ N, full_matrices=False)
    keep = sigma > 1e-10 * max(np.linalg.norm(D, 2), 1e-300)
    z = Vt[keep].T @ ((U[:, keep].T @ (Sbar @ dw1)) / sigma[keep])
    return w_ref + N @ z


def motion_error(model, w, w_expected, w_slider, w_ref) -> float:
    """|D (w - w_expected)| relative to the size of the requested and reference motion."""
    D = model.deltas
    scale = np.linalg.norm(D @ (w_slider - w_ref)) + np.linalg.norm(D @ w_ref) + 1e-300
    return float(np.linalg.norm(D @ (w - w_expected)) / scale)


def objective(model, selection, alpha, w, w_slider, w_ref) -> float:
    D = model.deltas.toarray()
    lw = selection_weights(model, selection)
    dw1, dw2 = w_slider - w_ref, w - w_ref
    return float(alpha * (lw * (D @ dw2) ** 2).sum() + ((1 - lw) * (D @ (dw2 - dw1)) ** 2).sum())


@st.composite
def rigs(draw):
    """A random rig with, at random, duplicate, dependent, empty and selection-only targets."""
    seed = draw(st.integers(0, 2**32 - 1))
    rng = np.random.default_rng(seed)
    n = draw(st.integers(3, 25))
    m = draw(st.integers(1, 9))
    deltas = rng.normal(size=(m, n, 3)) * rng.uniform(0.01, 10.0)
    local = draw(st.booleans())
    if local:  # each target a local patch, as in real rigs
        for k in range(m):
            start = rng.integers(0, n)
            deltas[k, (np.arange(n) - start) % n > max(1, n // 3)] = 0.0
    for k in range(1, m):
        kind = draw(st.sampled_from(["plain", "plain", "duplicate", "dependent", "empty"]))
        if kind == "duplicate":
            deltas[k] = deltas[rng.integers(0, k)]
        elif kind == "dependent":
            deltas[k] = rng.normal() * deltas[rng.integers(0, k)] + rng.normal() * deltas[0]
        elif kind == "empty":
            deltas[k] = 0.0
    model = BlendshapeModel(rng.normal(size=(n, 3)), deltas, [f"t{k}" for k in range(m)])
    count = draw(st.integers(1, 3 * n))
    coordinates = rng.choice(3 * n, size=count, replace=False)
    soft = draw(st.booleans())
    weights = rng.uniform(0.05, 1.0, size=count) if soft else None
    selection = Selection(coordinates, weights)
    if draw(st.booleans()) and n > 2:  # a target that moves only selected coordinates
        only = np.zeros(3 * n)
        only[coordinates] = rng.normal(size=count)
        deltas = np.concatenate([deltas, only.reshape(1, n, 3)])
        model = BlendshapeModel(model.neutral, deltas, [f"t{k}" for k in range(m + 1)])
        m += 1
    w_slider = rng.normal(size=m)
    w_ref = rng.normal(size=m) if draw(st.booleans()) else np.zeros(m)
    return model, selection, w_slider, w_ref


def with_ranges(model: BlendshapeModel, seed: int) -> BlendshapeModel:
    """The rig with random slider ranges: some negative, some narrow."""
    rng = np.random.default_rng(seed)
    ranges = np.sort(rng.uniform(-1.5, 1.5, size=(model.n_targets, 2)), axis=1)
    ranges[:, 1] += 0.05
    return BlendshapeModel(model.neutral, model.deltas, model.names, ranges=ranges)


def drag_prior_costs(model, drags, w_start, locality=1.0, used_cost=0.5):
    """Each slider's cost in a drag's regulariser, from the dense deltas: its locality is its
    largest motion of a dragged vertex over that plus its largest motion of a vertex farther
    than 2 cm from every dragged one (at least 0.05); the cost is (best / its)^(2 locality),
    halved (``used_cost``) for a slider away from 0."""
    n, m = model.n_vertices, model.n_targets
    motion = np.linalg.norm(model.deltas.toarray().reshape(n, 3, m), axis=1)
    vertices = [d.vertex for d in drags]
    near = motion[vertices].max(axis=0)
    distance = np.min(
        [np.linalg.norm(model.neutral - model.neutral[v], axis=1) for v in vertices], axis=0
    )
    far = motion[distance > model.from_mm(20.0)].max(axis=0, initial=0.0)
    ratio = np.array([a / (a + b) if a + b > 0 else 0.0 for a, b in zip(near, far, strict=True)])
    ratio = np.maximum(ratio, 0.05)
    costs = (ratio.max() / ratio) ** (2 * locality)
    costs[np.abs(w_start) > 0.01] *= used_cost
    return costs


def manipulation_system(model, drags, pins=(), held=None, alpha=0.0, regularisation=1e-3,
                        costs=None):  # fmt: skip
    """The stacked rows ``[A; sqrt(mu costs) I]`` and right-hand side of a drag, from the dense
    deltas: each drag's directions times its vertex's rows, pins at 100x (weight 1e4), the held
    rows at sqrt(a l), and mu relative to the strongest slider of the drag (``costs``: each
    slider's cost, default 1)."""
    D = model.deltas.toarray()
    m = model.n_targets
    drag_rows = [np.asarray(d.directions) @ D[3 * d.vertex : 3 * d.vertex + 3] for d in drags]
    drag_rhs = [np.asarray(d.directions) @ np.asarray(d.displacement) for d in drags]
    rows = list(drag_rows) + [100.0 * D[3 * q : 3 * q + 3] for q in pins]
    rhs = list(drag_rhs) + [np.zeros(3) for _ in pins]
    if held is not None and held and alpha > 0:
        rows.append(np.sqrt(alpha * held.weights)[:, None] * D[held.coordinates])
        rhs.append(np.zeros(len(held.coordinates)))
    A = np.vstack(rows) if rows else np.zeros((0, m))
    drag_part = np.vstack(drag_rows) if drag_rows else np.zeros((0, m))
    strongest = (drag_part**2).sum(axis=0).max(initial=0.0)
    if strongest == 0.0:
        strongest = (A**2).sum(axis=0).max(initial=0.0) or 1.0
    mu = regularisation * strongest
    costs = np.ones(m) if costs is None else np.asarray(costs)
    stacked = np.vstack([A, np.diag(np.sqrt(mu * costs))])
    b = np.concatenate([*rhs, np.zeros(m)]) if rhs else np.zeros(m)
    return stacked, b


def dense_manipulation(model, w_start, drags, *, lower=None, upper=None, **terms):
    """The slider change of a drag by a dense least-squares solve (lsq_linear with bounds;
    fixed sliders, ``lower == upper``, taken out first as it wants a non-empty box)."""
    A, b = manipulation_system(model, drags, **terms)
    if lower is None:
        return exact_least_squares(A, b)
    x = np.array(lower, dtype=np.float64)
    free = lower < upper
    if free.any():
        rest = b - A[:, ~free] @ x[~free]
        with np.errstate(under="ignore"):  # scipy's own line search may underflow, harmlessly
            x[free] = scipy.optimize.lsq_linear(
                A[:, free], rest, bounds=(lower[free], upper[free]), method="bvls", tol=1e-14
            ).x
    return x


def exact_least_squares(A, b) -> np.ndarray:
    """``argmin |A x - b|`` (A of full column rank) in exact rational arithmetic: the normal
    equations of the float64 entries, eliminated with fractions, rounded once at the end.
    Floating-point least squares loses up to cond(A)^2 * eps where the residual is large (a drag
    the rig cannot follow), more than the solver's own error; this loses nothing."""
    from fractions import Fraction

    m = A.shape[1]
    exact = [[Fraction(float(value)) for value in row] for row in A]
    rhs = [Fraction(float(value)) for value in b]
    normal = [
        [sum((row[i] * row[j] for row in exact), Fraction(0)) for j in range(m)]
        + [sum((row[i] * r for row, r in zip(exact, rhs, strict=True)), Fraction(0))]
        for i in range(m)
    ]
    for k in range(m):  # Gauss-Jordan; the normal matrix is positive definite: no pivoting
        pivot = normal[k][k]
        normal[k] = [value / pivot for value in normal[k]]
        for i in range(m):
            if i != k and normal[i][k]:
                factor = normal[i][k]
                normal[i] = [a - factor * c for a, c in zip(normal[i], normal[k], strict=True)]
    return np.array([float(row[m]) for row in normal])


def box_kkt_violation(A, b, x, lower, upper) -> float:
    """How far ``x`` is from optimal for ``min |A x - b|^2`` in the box, relative to the
    gradient's scale: the projected gradient's largest entry."""
    gradient = A.T @ (A @ x - b)
    projected = np.where(
        x <= lower,
        np.minimum(gradient, 0.0),
        np.where(x >= upper, np.maximum(gradient, 0.0), gradient),
    )
    projected[lower == upper] = 0.0  # fixed
    scale = np.abs(A.T @ b).max(initial=0.0) + np.abs(A).max(initial=0.0) ** 2 * (
        1 + np.abs(x).max(initial=0.0)
    )
    return float(np.abs(projected).max(initial=0.0) / max(scale, 1e-300))


def pygltflib_weights(path, animation: int, at: np.ndarray) -> np.ndarray:
    """The first channel's LINEAR weights at the times ``at`` of the glTF file ``path``'s
    animation ``animation``: an independent decoding (pygltflib parses, numpy reads the bytes)."""
    import pygltflib

    gltf = pygltflib.GLTF2().load(str(path))
    blob = (path.parent / gltf.buffers[0].uri).read_bytes()

    def floats(index):
        accessor = gltf.accessors[index]
        view = gltf.bufferViews[accessor.bufferView]
        start = (view.byteOffset or 0) + (accessor.byteOffset or 0)
        return np.frombuffer(blob, "<f4", accessor.count, start).astype(np.float64)

    sampler = gltf.animations[animation].samplers[0]
    times, outputs = floats(sampler.input), floats(sampler.output)
    outputs = outputs.reshape(len(times), -1)
    return np.column_stack([np.interp(at, times, outputs[:, k]) for k in range(outputs.shape[1])])
