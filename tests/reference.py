"""Straightforward dense references for the solver tests (no cleverness, no Gram matrix)."""

from __future__ import annotations

import numpy as np
import scipy.linalg
import scipy.optimize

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
        c = scipy.optimize.lsq_linear(A, b, bounds=(lo, hi), tol=1e-14, max_iter=5000).x
    return w_slider + E @ c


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
