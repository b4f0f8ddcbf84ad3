"""The edit layer's keys sampled against hand-computed values, the layered correction of a clip
against per-frame dense least squares, and a clip solved frame by frame only where its inputs
changed."""

import numpy as np
import pytest
from reference import dense_solve, random_model

from blendatten_core import AttenuationSolver, Selection, SolverSettings
from blendatten_core.timeline import Animation, ClipSolve, EditLayer, KeyTrack


def track(frames, values, step):
    return KeyTrack(np.array(frames), np.array(values, float), np.array(step, bool))


def test_linear_keys_blend_and_step_keys_hold_until_the_next():
    keys = track([2, 6, 8], [1.0, 3.0, -1.0], [False, True, False])
    # Before the first key its value holds; 2 -> 6 linear; 6 holds (step) until 8; then -1.
    expected = [1, 1, 1, 1.5, 2, 2.5, 3, 3, -1, -1, -1]
    np.testing.assert_allclose(keys.sample(11), expected)


def test_a_single_key_holds_everywhere():
    np.testing.assert_allclose(track([4], [0.25], [False]).sample(6), [0.25] * 6)


def test_keys_are_set_replaced_and_deleted():
    layer = EditLayer().with_keys([0, 2], 5, [0.5, -0.5], "linear")
    layer = layer.with_keys([0], 10, 1.0, "step").with_keys([0], 5, 0.25, "linear")
    assert layer.key_count == 4 - 1  # the second key at frame 5 replaced the first
    np.testing.assert_array_equal(layer.key_frames(), [5, 10])
    np.testing.assert_array_equal(layer.key_frames([2]), [5])
    assert layer.keyed(0, 10) and not layer.keyed(2, 10)
    offsets = layer.offsets(12, 3)
    np.testing.assert_allclose(offsets[:, 0], [0.25] * 6 + [0.4, 0.55, 0.7, 0.85, 1.0, 1.0])
    np.testing.assert_allclose(offsets[:, 2], -0.5)
    assert not offsets[:, 1].any()
    layer = layer.without_keys([0, 2], 5)
    assert set(layer.tracks) == {0} and layer.key_count == 1
    assert layer.without_keys([0], 10).tracks == {}
    with pytest.raises(ValueError, match="interpolation"):
        layer.with_keys([0], 1, 1.0, "cubic")


def test_offsets_baked_into_keys_give_the_same_offsets(rng):
    offsets = np.zeros((9, 4))
    offsets[:, 1] = rng.normal(size=9)
    offsets[:, 3] = 0.7
    layer = EditLayer.from_offsets(offsets)
    assert set(layer.tracks) == {1, 3} and layer.tracks[3].frames.size == 1
    np.testing.assert_array_equal(layer.offsets(9, 4), offsets)


def test_keys_ask_for_slider_values_over_the_base():
    base = np.linspace(0, 0.8, 5)[:, None] * np.ones((1, 2))
    animation = Animation("clip", base, 30.0).keyed([1], 2, [0.9], "linear")
    # One key: the offset 0.9 - base(2) = 0.5 holds at every frame over the moving base.
    np.testing.assert_allclose(animation.requested[:, 1], base[:, 1] + 0.5)
    np.testing.assert_array_equal(animation.requested[:, 0], base[:, 0])
    merged = animation.merged()
    np.testing.assert_array_equal(merged.base, animation.requested)
    assert merged.edit.key_count == 0


def layered(rng, bounds, frames=10):
    model = random_model(rng, n=25, m=6)
    base = rng.uniform(0, 1, size=(frames, 6))
    animation = Animation("clip", base, 24.0)
    for frame in (0, 4, 9):
        animation = animation.keyed([1, 3], frame, rng.uniform(0, 1, 2), "linear")
    selection = Selection.from_vertices([3, 4])
    settings = SolverSettings(selection, free=tuple(range(6)), bounds=bounds)
    return model, animation, settings


@pytest.mark.parametrize("bounds", [False, True])
def test_a_layered_clip_is_corrected_frame_by_frame_as_single_poses(rng, bounds):
    """applied(t) = base(t) + dw2(t), dw2(t) the correction of the edit layer's dw1(t): per-frame
    dense least squares, unbounded and within the ranges."""
    model, animation, settings = layered(rng, bounds)
    solver = AttenuationSolver(model)
    clip = ClipSolve(solver)
    clip.update(animation, settings)
    applied = clip.applied_all()
    for t in range(animation.frame_count):
        expected = dense_solve(
            model, settings.selection, solver.alpha, animation.requested[t], animation.base[t],
            bounds=bounds,
        )  # fmt: skip
        np.testing.assert_allclose(applied[t], expected, atol=1e-7)
        np.testing.assert_allclose(clip.applied(t), expected, atol=1e-7)
    before, after = clip.held_motion()
    held = solver.held_motion(applied - animation.base)
    np.testing.assert_allclose(after, held)
    assert np.all(after <= before + 1e-12)  # the correction never moves the held points more
    metrics = clip.metrics(4)
    assert metrics.selected_motion_after == pytest.approx(after[4])
    assert metrics.selected_motion_before == pytest.approx(before[4])


def test_scrubbing_solves_each_frame_once_and_an_edit_only_the_frames_it_changes(rng):
    model, animation, settings = layered(rng, True, frames=30)
    clip = ClipSolve(AttenuationSolver(model))
    clip.update(animation, settings)
    for _ in range(3):  # scrub back and forth over the clip
        for frame in [*range(30), *range(29, -1, -1)]:
            clip.applied(frame)
    assert clip.solved_frames == 30
    # A key between the keys at 4 and 9 changes frames 5..8 only.
    edited = animation.keyed([1], 6, [0.123], "linear")
    changed = np.flatnonzero(np.any(edited.requested != animation.requested, axis=1))
    np.testing.assert_array_equal(changed, [5, 6, 7, 8])
    clip.update(edited, settings)
    clip.applied_all()
    assert clip.solved_frames == 30 + 4
    # New settings (another a) re-solve everything; the same ones nothing.
    clip.update(edited, settings)
    clip.applied_all()
    assert clip.solved_frames == 34
    clip.update(edited, SolverSettings(settings.selection, alpha=3.0, free=settings.free))
    clip.applied_all()
    assert clip.solved_frames == 64


def test_a_clip_is_solved_with_its_free_sliders_listed(rng):
    model, animation, _ = layered(rng, False)
    with pytest.raises(ValueError, match="listed"):
        ClipSolve(AttenuationSolver(model)).update(animation, SolverSettings(free="used"))


def test_an_animation_refuses_bad_frames_and_rates():
    with pytest.raises(ValueError, match="at least one frame"):
        Animation("x", np.zeros((0, 3)), 30.0)
    with pytest.raises(ValueError, match="NaN"):
        Animation("x", np.full((2, 3), np.nan), 30.0)
    with pytest.raises(ValueError, match="frame rate"):
        Animation("x", np.zeros((2, 3)), 0.0)
