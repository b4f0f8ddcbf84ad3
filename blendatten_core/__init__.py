"""blendatten's numerical core: blendshape models, selections and selected motion attenuation.

Depends on numpy and scipy (and threadpoolctl, for the BLAS thread limit); never imports a GL or
UI module.  Names are imported lazily: importing the package costs nothing.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING

__version__ = "0.1.0"

_EXPORTS = {
    "TOL": "tolerances",
    "Tolerances": "tolerances",
    "InputError": "errors",
    "BlendshapeModel": "model",
    "Selection": "selection",
    "AttenuationSolver": "solver",
    "CurveResult": "solver",
    "SolveMetrics": "solver",
    "SolveResult": "solver",
    "SolveStatus": "solver",
    "SolverSettings": "solver",
    "attenuation_factor": "solver",
    "literal_solve": "solver",
    "examples": None,
}
__all__ = [
    "TOL",
    "AttenuationSolver",
    "BlendshapeModel",
    "CurveResult",
    "InputError",
    "Selection",
    "SolveMetrics",
    "SolveResult",
    "SolveStatus",
    "SolverSettings",
    "Tolerances",
    "attenuation_factor",
    "examples",
    "literal_solve",
]


def __getattr__(name: str):
    if name not in _EXPORTS:
        raise AttributeError(f"module 'blendatten_core' has no attribute {name!r}")
    module = _EXPORTS[name]
    if module is None:
        return importlib.import_module(f".{name}", __name__)
    return getattr(importlib.import_module(f".{module}", __name__), name)


if TYPE_CHECKING:
    from . import examples
    from .errors import InputError
    from .model import BlendshapeModel
    from .selection import Selection
    from .solver import (
        AttenuationSolver,
        CurveResult,
        SolveMetrics,
        SolveResult,
        SolverSettings,
        SolveStatus,
        attenuation_factor,
        literal_solve,
    )
    from .tolerances import TOL, Tolerances
