"""LinearSteps: a linear function's values along a line of inputs, stepped and still exact."""

import numpy as np

from blendatten_core.lines import LinearSteps


def counting(matrix, evaluations):
    def evaluate(x):
        evaluations.append(1)
        return (matrix @ x, -(matrix @ x))

    return evaluate


def close(values, matrix, x):
    scale = 1e-12 * np.abs(matrix).max() * np.abs(x).max()
    return np.allclose(values[0], matrix @ x, rtol=0, atol=scale) and np.allclose(
        values[1], -(matrix @ x), rtol=0, atol=scale
    )


def test_points_on_a_line_are_evaluated_twice_then_stepped_to(rng):
    """Every value equals the function's; only the first two points of a line (and every
    ``exact_every``-th step along it, and a point off it) cost an evaluation."""
    matrix = rng.normal(size=(11, 9))
    evaluations = []
    evaluate = counting(matrix, evaluations)
    steps = LinearSteps()
    start, direction = rng.normal(size=9), rng.normal(size=9)
    for count, t in enumerate(np.cumsum(rng.uniform(-0.3, 0.5, 40)), start=1):
        x = start + t * direction
        assert close(steps("f", x, lambda x=x: evaluate(x)), matrix, x)
        assert len(evaluations) == min(count, 2)
    elsewhere = rng.normal(size=9)
    assert close(steps("f", elsewhere, lambda: evaluate(elsewhere)), matrix, elsewhere)
    assert len(evaluations) == 3
    steps.exact_every = 5
    other = rng.normal(size=9)
    for t in np.cumsum(rng.uniform(0.1, 0.5, 12)):
        x = elsewhere + t * other
        assert close(steps("f", x, lambda x=x: evaluate(x)), matrix, x)
    assert len(evaluations) == 3 + 2  # the step onto the new line, then one after 5 steps on it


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
    assert close(steps("g", x, lambda: evaluate(x)), matrix, x)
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
    x = rng.normal(size=3)
    first = steps("f", x, lambda: (matrix @ x,))[0]
    first[:] = 0.0
    assert np.allclose(steps("f", x, lambda: (matrix @ x,))[0], matrix @ x)
