"""blendatten's numerical core: blendshape models, selections and selected motion attenuation.

Depends on numpy and scipy only; never imports a GL or UI module.
"""

from .errors import InputError
from .model import BlendshapeModel
from .selection import Selection
from .solver import AttenuationSolver, SolveMetrics, attenuation_factor, literal_solve
from .tolerances import TOL, Tolerances

__all__ = [
    "TOL",
    "AttenuationSolver",
    "BlendshapeModel",
    "InputError",
    "Selection",
    "SolveMetrics",
    "Tolerances",
    "attenuation_factor",
    "literal_solve",
]
__version__ = "0.1.0"
