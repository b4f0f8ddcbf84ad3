"""LinearSteps: a linear function's values along a line of inputs, stepped and still exact."""

import numpy as np

from blendatten_core.lines import LinearSteps


class Line:
    """f(x) = (M x, -M x) through a LinearSteps, counting f's evaluations, on points of the line
    ``start + t direction``; with ``noise``, each evaluation off by that much (relative), as a
    solve's rounding would be."""

    def __init__(self, rng, rows: int, columns: int, noise: float = 0.0):
        self.rng, self.noise = rng, noise
        self.matrix = rng.normal(size=(rows, columns))
        self.start, self.direction = rng.normal(size=columns), rng.normal(size=columns)
        self.steps = LinearSteps()
        self.evaluations = 0

    def evaluate(self, x):
        self.evaluations += 1
        value = self.matrix @ x
        if self.noise:
            value = value + self.noise * np.abs(value).max() * self.rng.uniform(-1, 1, value.shape)
        return (value, -value)

    def values(self, x):
        return self.steps(x, lambda: self.evaluate(x))

    def error(self, x) -> float:
        """The largest error of the values at ``x``, relative to the largest value."""
        values, exact = self.values(x), self.matrix @ x
        wrong = max(np.abs(values[0] - exact).max(), np.abs(values[1] + exact).max())
        return wrong / np.abs(exact).max()

    def error_at(self, t: float) -> float:
        return self.error(self.start + t * self.direction)


def test_points_on_a_line_are_stepped_to_between_ever_fewer_evaluations(rng):
    """Every value equals the function's; evaluated are the first two points, then a point each
    time the line's reach (four lengths of it) is passed, each making a longer line."""
    line = Line(rng, 11, 9)
    for t in range(40):
        assert line.error_at(t) < 1e-13
    assert line.evaluations == 4  # at t = 0 and 1, then 6 (5 > 4 x 1) and 27 (21 > 4 x 5)
    # Back along the line: within reach of the last evaluated point (t = 27, the line 21 long).
    for t in range(39, -1, -1):
        assert line.error_at(t) < 1e-13
    assert line.evaluations == 4
    assert line.error(rng.normal(size=9)) < 1e-13  # off the line: evaluated
    assert line.evaluations == 5


def test_a_line_from_a_tiny_first_step_stays_as_exact_as_an_evaluation(rng):
    """Evaluations off by their rounding and a first step a millionth of the point: the line's
    rate is then off by rounding / step, but the reach keeps each stepped value within a few
    times an evaluation's error (stepping 4000 first steps on would be 4000 times it)."""
    noise = 1e-13
    line = Line(rng, 30, 20, noise)
    for t in [0.0, 1e-6, *np.linspace(1e-3, 4.0, 400)]:
        assert line.error_at(t) < 20 * noise
    assert line.evaluations < 20


def test_exact_every_bounds_the_steps_between_evaluations(rng):
    line = Line(rng, 5, 4)
    line.steps.exact_every = 5
    # A long line, then short steps near its end: well within its reach.
    for t in [0.0, 1.0, *(1.0 + 0.01 * np.arange(1, 31))]:
        line.error_at(t)
    assert line.evaluations == 2 + 30 // 6  # the two first, then after every 5 steps


def test_steps_far_below_their_rounding_make_no_line(rng):
    line = Line(rng, 5, 4)
    for t in (0.0, 1e-9, 2e-9, 3e-9):
        line.error_at(t)
    assert line.evaluations == 4


def test_the_values_returned_are_the_callers_to_change(rng):
    line = Line(rng, 3, 3)
    for t in (0.0, 1.0, 2.0, 2.0):  # evaluated, evaluated, stepped, the same point again
        x = line.start + t * line.direction
        values = line.values(x)
        assert np.allclose(values[0], line.matrix @ x)
        values[0][:] = 0.0


def test_a_point_that_is_not_finite_is_evaluated_not_stepped_to(rng):
    line = Line(rng, 4, 4)
    for t in (0.0, 1.0):
        line.error_at(t)
    for bad in (np.nan, np.inf):
        x = line.start + 2.0 * line.direction
        x[1] = bad
        with np.errstate(invalid="ignore", over="ignore"):
            line.values(x)
    assert line.evaluations == 4
