"""Every numerical threshold of the core in one place, used by code and tests alike."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Tolerances:
    #: A coordinate is *active* when some target moves it by more than this fraction of the
    #: model's largest |delta| (PAPER.md, decision 2).  Also the level below which loaders drop
    #: float noise from deltas, so that targets stay sparse.
    active_rtol: float = 1e-6
    #: Eigenvalues of the Gram matrix G = D^T D below ``rank_rtol * max eigenvalue`` are treated as
    #: zero: such weight combinations move nothing (duplicate or dependent targets).  On the
    #: singular values of D this is a cut at about 1e-6 of the largest.
    rank_rtol: float = 1e-12
    #: Attenuation modes whose selected-motion fraction (an eigenvalue in [0, 1]) is below this are
    #: dropped: the selection does not see them.
    mode_tol: float = 1e-10
    #: Box-constrained solve: relative tolerance on the KKT conditions.
    kkt_rtol: float = 1e-10
    #: Slider weights beyond this magnitude are refused as input: no rig means them, and far
    #: beyond it blends overflow to Inf.
    max_weight: float = 1e6


TOL = Tolerances()
