"""A linear function's values along a line of inputs, stepped instead of evaluated.

A slider dragged with attenuation engaged moves the solver's data along a line for as long as
the same sliders stay at their limits, and everything linear in that data (the face solution
of the box-constrained problem, the Gram matrix times the correction) then moves along a line
too.  :class:`LinearSteps` evaluates such a function at two points, takes the line through the
two values, and steps along it for the inputs that follow it: O(size) each instead of the
function's own cost (triangular solves over a factor, a pass over an m x m matrix).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np


class LinearSteps:
    """Values of one linear function at a sequence of inputs (one instance per function).

    ``steps(point, evaluate)`` returns ``evaluate()`` (a tuple of arrays) or, where the point
    lies on the line through the last two points evaluated, the values there
    along that line: the last evaluated values plus the distance from them times the line's
    rate.  Both ends of a line are evaluated (never stepped to), and a point farther from the
    last evaluated one than :attr:`reach` times the line's length, or :attr:`exact_every` steps
    on, is evaluated again (and makes a longer line), so a stepped value is within a few times
    the rounding of an evaluated one however far the line goes.
    """

    #: steps taken from one evaluated point before the function is evaluated again
    exact_every = 64
    #: how far from the last evaluated point a step may go, in lengths of the line
    reach = 4.0
    #: how far off the line a point may be, relative to its largest entry: its own rounding
    #: (what the function's value cannot tell from the point on the line)
    parallel_tolerance = 1e-13
    #: lines shorter than this (relative to the point) are not taken: the rounding of their
    #: ends over their length would tilt them
    min_step = 1e-6

    def __init__(self):
        self._point: np.ndarray | None = None  # the last point evaluated
        self._values: tuple[np.ndarray, ...] = ()  # its values
        #: (unit direction, values per unit, length) of the line ending at the last point
        self._line: tuple[np.ndarray, tuple[np.ndarray, ...], float] | None = None
        self._steps = 0  # taken since the last evaluation

    def __call__(
        self, point: np.ndarray, evaluate: Callable[[], tuple[np.ndarray, ...]]
    ) -> tuple[np.ndarray, ...]:
        if self._point is not None and np.array_equal(point, self._point):
            return tuple(value.copy() for value in self._values)
        if self._line is not None and self._steps < self.exact_every:
            stepped = self._along(point)
            if stepped is not None:
                self._steps += 1
                return stepped
        values = tuple(evaluate())
        if self._point is not None:
            step = point - self._point
            length = float(np.linalg.norm(step))
            if length > self.min_step * max(1.0, float(np.abs(point).max())):
                changes = zip(values, self._values, strict=True)
                self._line = (step / length, tuple((new - old) / length for new, old in changes),
                              length)  # fmt: skip
            # (else the line kept stays: it is the function's, at any point)
        self._point, self._values, self._steps = point.copy(), values, 0
        return tuple(value.copy() for value in values)

    def _along(self, point: np.ndarray) -> tuple[np.ndarray, ...] | None:
        unit, rates, length = self._line
        step = point - self._point
        distance = float(step @ unit)
        # Written so that a point that is not finite fails both tests (and is evaluated).
        if not abs(distance) <= self.reach * length:
            return None
        scale = max(float(np.abs(point).max()), float(np.abs(self._point).max()))
        if not np.abs(step - distance * unit).max() <= self.parallel_tolerance * scale:
            return None
        return tuple(
            value + distance * rate for value, rate in zip(self._values, rates, strict=True)
        )
