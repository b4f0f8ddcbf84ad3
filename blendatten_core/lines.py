"""A linear function's values along a line of inputs, stepped instead of evaluated.

A slider dragged with attenuation engaged moves the solver's data along a line for as long as
the same sliders stay at their limits, and everything linear in that data (the face solution
of the box-constrained problem, the Gram matrix times the correction) then moves along a line
too.  :class:`LinearSteps` evaluates such a function twice, takes the line through the two
values, and steps along it for the inputs that follow it: O(size) each instead of the
function's own cost (triangular solves over a factor, a pass over an m x m matrix).
"""

from __future__ import annotations

from collections.abc import Callable, Hashable

import numpy as np


class LinearSteps:
    """Values of one linear function (per ``key``) at a sequence of inputs.

    ``steps(key, point, evaluate)`` returns ``evaluate()`` (a tuple of arrays) or, where the
    point lies on the line from the last point along the direction kept for this key, the last
    values plus the step times that direction's: exact up to rounding.  A direction comes from
    two evaluated points in a row (a point stepped to would tilt it by its rounding over the
    step); every :attr:`exact_every` steps the function is evaluated again, so rounding never
    adds up.  Another key forgets the direction.
    """

    #: steps taken along a direction before the function is evaluated again
    exact_every = 64
    #: how far from the direction a step may stray, relative to its largest entry: the
    #: caller's rounding, never a real change of direction
    parallel_tolerance = 1e-9
    #: steps shorter than this (relative to the point) give no direction: their rounding
    #: (ulp / length) would tilt it
    min_step = 1e-6

    def __init__(self):
        self._key: Hashable | None = None
        self._point: np.ndarray | None = None
        self._values: tuple[np.ndarray, ...] = ()
        self._direction: tuple[np.ndarray, tuple[np.ndarray, ...]] | None = None  # (unit, per unit)
        self._steps = 0  # taken since the last evaluation

    def __call__(
        self, key: Hashable, point: np.ndarray, evaluate: Callable[[], tuple[np.ndarray, ...]]
    ) -> tuple[np.ndarray, ...]:
        same = self._point is not None and key == self._key
        if same and np.array_equal(point, self._point):
            return tuple(value.copy() for value in self._values)
        if same and self._direction is not None and self._steps < self.exact_every:
            unit, per_unit = self._direction
            step = point - self._point
            distance = float(step @ unit)
            if np.abs(step - distance * unit).max() <= self.parallel_tolerance * np.abs(step).max():
                self._values = tuple(
                    value + distance * rate
                    for value, rate in zip(self._values, per_unit, strict=True)
                )
                self._point, self._steps = point.copy(), self._steps + 1
                return tuple(value.copy() for value in self._values)
        values = tuple(evaluate())
        if not same:
            self._direction = None
        elif self._steps == 0:
            step = point - self._point
            length = float(np.linalg.norm(step))
            if length > self.min_step * max(1.0, float(np.abs(point).max())):
                self._direction = (
                    step / length,
                    tuple(
                        (new - old) / length for new, old in zip(values, self._values, strict=True)
                    ),
                )
        # (after steps along it, the direction kept stays: it is the function's, at any point)
        self._key, self._point, self._values, self._steps = key, point.copy(), values, 0
        return tuple(value.copy() for value in values)

    def forget(self) -> None:
        """Drop the last point and direction (the function changed under the same key)."""
        self._key, self._point, self._values, self._direction = None, None, (), None
