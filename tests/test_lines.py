"""LinearSteps: a linear function's values along a line of inputs, stepped and still exact."""

import numpy as np

from blendatten_core.lines import LinearSteps


def counting(matrix, evaluations, noise=0.0, rng=None):
    """f(x) = (M x, -M x), counting its evaluations; with ``noise``, each evaluation off by
    that much (relative), as a solve's rounding would be."""

    def evaluate(x):
        evaluations.append(1)
        value = matrix @ x
        if noise:
            value = value + noise * np.abs(value).max() * rng.uniform(-1, 1, value.shape)
        return (value, -value)

    return evaluate


def error(values, matrix, x) -> float:
    """The largest error of f's values, relative to the largest value."""
    exact = matrix @ x
    return (
        max(np.abs(values[0] - exact).max(), np.abs(values[1] + exact).max()) / np.abs(exact).max()
    )


def test_points_on_a_line_are_stepped_to_between_ever_fewer_evaluations(rng):
    """Every value equals the function's; evaluated are the first two points, then a point each
    time the line's reach (four lengths of it) is passed, each making a longer line."""
    matrix = rng.normal(size=(11, 9))
    evaluations = []
    evaluate = counting(matrix, evaluations)
    steps = LinearSteps()
    start, direction = rng.normal(size=9), rng.normal(size=9)
    for t in range(40):
        x = start + t * direction
        assert error(steps("f", x, lambda x=x: evaluate(x)), matrix, x) < 1e-13
    assert len(evaluations) == 4  # at t = 0 and 1, then 6 (5 > 4 x 1) and 27 (21 > 4 x 5)
    # Back along the line: within reach of the last evaluated point (t = 27, the line 21 long).
    for t in range(39, -1, -1):
        x = start + t * direction
        assert error(steps("f", x, lambda x=x: evaluate(x)), matrix, x) < 1e-13
    assert len(evaluations) == 4
    elsewhere = rng.normal(size=9)  # off the line: evaluated
    assert error(steps("f", elsewhere, lambda: evaluate(elsewhere)), matrix, elsewhere) < 1e-13
    assert len(evaluations) == 5


def test_a_line_from_a_tiny_first_step_stays_as_exact_as_an_evaluation(rng):
    """Evaluations off by their rounding and a first step a millionth of the point: the line's
    rate is then off by rounding / step, but the reach keeps each stepped value within a few
    times an evaluation's error (stepping 4000 first steps on would be 4000 times it)."""
    matrix = rng.normal(size=(30, 20))
    evaluations = []
    noise = 1e-13
    evaluate = counting(matrix, evaluations, noise, rng)
    steps = LinearSteps()
    start, direction = rng.normal(size=20), rng.normal(size=20)
    for t in [0.0, 1e-6, *np.linspace(1e-3, 4.0, 400)]:
        x = start + t * direction
        assert error(steps("f", x, lambda x=x: evaluate(x)), matrix, x) < 20 * noise
    assert len(evaluations) < 20


def test_exact_every_bounds_the_steps_between_evaluations(rng):
    matrix = rng.normal(size=(5, 4))
    evaluations = []
    evaluate = counting(matrix, evaluations)
    steps = LinearSteps()
    steps.exact_every = 5
    start, direction = rng.normal(size=4), rng.normal(size=4)
    # A long line, then short steps near its end: well within its reach.
    for t in [0.0, 1.0, *(1.0 + 0.01 * np.arange(1, 31))]:
        x = start + t * direction
        steps("f", x, lambda x=x: evaluate(x))
    assert len(evaluations) == 2 + 30 // 6  # the two first, then after every 5 steps


def test_another_key_a_tiny_step_or_forget_start_the_line_again(rng):
    matrix = rng.normal(size=(5, 4))
    evaluations = []
    evaluate = counting(matrix, evaluations)
    steps = LinearSteps()
    a, d = rng.normal(size=4), rng.normal(size=4)
    for t in (0.0, 0.1, 0.2):
        steps("f", a + t * d, lambda t=t: evaluate(a + t * d))
    assert len(evaluations) == 2
    steps("g", a + 0.3 * d, lambda: evaluate(a + 0.3 * d))  # another function
    steps("g", a + 0.4 * d, lambda: evaluate(a + 0.4 * d))
    assert len(evaluations) == 4
    x = a + 0.5 * d
    assert error(steps("g", x, lambda: evaluate(x)), matrix, x) < 1e-13
    assert len(evaluations) == 4
    steps.forget()
    steps("g", a + 0.6 * d, lambda: evaluate(a + 0.6 * d))
    assert len(evaluations) == 5
    tiny = LinearSteps()
    calls = []
    for t in (0.0, 1e-9, 2e-9, 3e-9):  # steps far below the rounding they would carry
        tiny("f", a + t * d, lambda t=t: counting(matrix, calls)(a + t * d))
    assert len(calls) == 4


def test_the_values_returned_are_the_callers_to_change(rng):
    matrix = rng.normal(size=(3, 3))
    steps = LinearSteps()
    a, d = rng.normal(size=3), rng.normal(size=3)
    for t in (0.0, 1.0, 2.0, 2.0):  # evaluated, evaluated, stepped, the same point again
        x = a + t * d
        values = steps("f", x, lambda x=x: (matrix @ x,))
        assert np.allclose(values[0], matrix @ x)
        values[0][:] = 0.0


def test_a_point_that_is_not_finite_is_evaluated_not_stepped_to(rng):
    matrix = rng.normal(size=(4, 4))
    evaluations = []
    evaluate = counting(matrix, evaluations)
    steps = LinearSteps()
    a, d = rng.normal(size=4), rng.normal(size=4)
    for t in (0.0, 1.0):
        steps("f", a + t * d, lambda t=t: evaluate(a + t * d))
    for bad in (np.nan, np.inf):
        x = a + 2.0 * d
        x[1] = bad
        with np.errstate(invalid="ignore", over="ignore"):
            steps("f", x, lambda x=x: evaluate(x))
    assert len(evaluations) == 4
