"""The pose blended on the GPU (compute shaders; here the software renderer runs them) is the CPU's
blend to float32 rounding, draws the same pixels, and is read back only when the CPU side asks
for it; where the GPU cannot, or should not, blend, the CPU does."""

import numpy as np
import pytest
from reference import grid_mesh
from test_render import render

from blendatten_core import BlendshapeModel, Selection
from blendatten_core.errors import SetupError
from blendatten_core.geometry import unit_normals, vertex_normals

EPS32 = float(np.finfo(np.float32).eps)


def grid_rig(rng, side=15, m=12) -> BlendshapeModel:
    """A wavy grid with overlapping sparse targets, each moving a patch of it (225 vertices and
    392 triangles: each pass ends in a part of a work group)."""
    rest, faces = grid_mesh(side, spacing=0.1)
    rest[:, 2] = 0.05 * np.sin(rest[:, 0] * 7) * np.cos(rest[:, 1] * 5)
    deltas = rng.normal(scale=0.02, size=(m, side * side, 3))
    deltas[rng.random((m, side * side)) < 0.7] = 0.0
    return BlendshapeModel(rest, deltas, [f"t{i}" for i in range(m)], faces=faces)


def drawn(renderer) -> tuple[np.ndarray, np.ndarray]:
    """The positions and the unit normals in the renderer's buffers (what the GPU draws)."""
    positions, normals = (np.frombuffer(buffer.read(), np.float32).reshape(-1, 3)
                          for buffer in (renderer.position_vbo, renderer.normal_vbo))  # fmt: skip
    return positions, unit_normals(normals)


@pytest.fixture
def renderers(ctx):
    from blendatten_app.renderer import Renderer

    made = []

    def make(model, pose_on):
        renderer = Renderer(ctx, model, pose_on=pose_on)
        made.append(renderer)
        return renderer

    yield make
    for renderer in made:
        renderer.release()


def test_gpu_poses_are_the_float64_blend_to_float32_rounding(renderers, rng):
    model = grid_rig(rng)
    gpu = renderers(model, "gpu")
    assert gpu.pose_device == "gpu" and gpu.gpu_pose is not None
    D = model.deltas.toarray()
    for step in range(12):
        weights = rng.uniform(-0.5, 1.5, model.n_targets) * (rng.random(model.n_targets) < 0.7)
        if step == 11:
            weights[:] = 0.0  # back to rest
        gpu.update_pose(weights)
        exact = model.neutral.reshape(-1) + D @ weights
        positions, normals = drawn(gpu)
        # float32 sums: a rounding for each term of a row, and one for the neutral.
        terms = np.abs(model.neutral.reshape(-1)) + np.abs(D) @ np.abs(weights)
        bound = (np.count_nonzero(D, axis=1) + 2) * EPS32 * terms
        assert np.all(np.abs(positions.reshape(-1) - exact) <= bound)
        # The normals of the float64 pose, to the rounding of positions in float32 over the
        # grid's 0.1 spacing.
        expected = vertex_normals(exact.reshape(-1, 3), model.faces)
        assert np.abs(normals - expected).max() < 1e-5
        np.testing.assert_array_equal(gpu.positions, positions)  # read back: the same


def test_a_gpu_pose_draws_the_pixels_of_the_cpu_pose(ctx, renderers, rng):
    from blendatten_app.camera import Camera
    from blendatten_app.renderer import RenderOptions

    from blendatten_core.resources import default_model

    face = default_model()
    gpu, cpu = renderers(face, "gpu"), renderers(face, "cpu")
    weights = rng.uniform(0, 1, face.n_targets)
    selection = Selection.from_vertices(np.arange(0, face.n_vertices, 97))
    for renderer in (gpu, cpu):
        renderer.set_selection(selection)
        renderer.update_pose(weights)
    low, high = face.neutral.min(axis=0), face.neutral.max(axis=0)
    camera = Camera.framing(low, high, view="three-quarter", aspect=1.0)
    for options in (RenderOptions(), RenderOptions(wireframe=True)):
        images = [render(ctx, renderer, camera, (200, 200), options).astype(int)
                  for renderer in (gpu, cpu)]  # fmt: skip
        assert np.abs(images[0] - images[1]).max() <= 1


def markers_of(renderer) -> np.ndarray:
    """(k, 7) the marker buffer: position, axes, weight of each selected vertex."""
    count = renderer.marker_count
    return np.frombuffer(renderer.marker_vbo.read(), np.float32)[: 7 * count].reshape(-1, 7)


def test_the_gpu_pose_is_read_back_only_when_asked_for(renderers, rng, monkeypatch):
    """A drag's frames, markers shown (however many), read nothing back; a pick reads the pose
    once."""
    from blendatten_app import gpu_pose

    reads = []
    read = gpu_pose.GpuPose.read_positions
    monkeypatch.setattr(gpu_pose.GpuPose, "read_positions",
                        lambda self: reads.append(1) or read(self))  # fmt: skip
    model = grid_rig(rng)
    gpu, cpu = renderers(model, "gpu"), renderers(model, "cpu")
    held = np.array([17, 40, 200])
    for renderer in (gpu, cpu):
        renderer.set_selection(Selection.from_vertices(held))
    weights = np.zeros(model.n_targets)
    for value in np.linspace(0, 1, 10):
        weights = weights.copy()
        weights[3] = value
        gpu.update_pose(weights)
    assert reads == []
    exact = model.neutral + (model.deltas @ weights).reshape(-1, 3)
    np.testing.assert_allclose(markers_of(gpu)[:, :3], exact[held], atol=1e-6)
    np.testing.assert_allclose(gpu.vertex_positions(held), exact[held], atol=1e-6)
    cpu.update_pose(weights)
    origin, direction = np.array([0.75, 0.75, 5.0]), np.array([0.0, 0.0, -1.0])
    hit = gpu.picker.pick(origin, direction, gpu.positions)
    assert reads == [1]
    expected = cpu.picker.pick(origin, direction, cpu.positions)
    assert (hit.triangle, hit.vertex) == (expected.triangle, expected.vertex)
    np.testing.assert_allclose(hit.point, expected.point, atol=1e-6)
    gpu.positions, gpu.vertex_positions(held)
    assert reads == [1]  # kept until the pose changes
    # Every vertex selected, a half of them on one axis, softly: the markers follow each pose
    # from the GPU, with the axes and weights of the new selection.
    everything = Selection.from_vertices(np.arange(model.n_vertices), "x", 0.5).add(
        np.arange(0, model.n_vertices, 2), "yz"
    )
    for renderer in (gpu, cpu):
        renderer.set_selection(everything)
    for _ in range(3):
        weights = rng.uniform(0, 1, model.n_targets)
        gpu.update_pose(weights)
        cpu.update_pose(weights)
        np.testing.assert_array_equal(markers_of(gpu)[:, 3:], markers_of(cpu)[:, 3:])
        np.testing.assert_allclose(markers_of(gpu)[:, :3], markers_of(cpu)[:, :3], atol=1e-6)
    assert reads == [1]


def test_heat_maps_on_the_gpu_are_the_cpus(renderers, rng, monkeypatch):
    """The heat of the motion from a reference pose, on the largest motion's scale or a given
    one, as the CPU maps it, with the same scale returned; no pose read back for it."""
    from blendatten_app import gpu_pose

    reads, maps = [], []
    read, heat_map = gpu_pose.GpuPose.read_positions, gpu_pose.GpuPose.heat_map
    monkeypatch.setattr(gpu_pose.GpuPose, "read_positions",
                        lambda self: reads.append(1) or read(self))  # fmt: skip
    monkeypatch.setattr(gpu_pose.GpuPose, "heat_map",
                        lambda self, *args: maps.append(1) or heat_map(self, *args))  # fmt: skip
    model = grid_rig(rng)
    gpu, cpu = renderers(model, "gpu"), renderers(model, "cpu")
    rest = np.zeros(model.n_targets)
    reference = rng.uniform(0, 1, model.n_targets) * (rng.random(model.n_targets) < 0.5)
    for step in range(7):
        weights = rng.uniform(0, 1, model.n_targets)
        against = (rest, reference, weights)[step % 3]  # the last: no motion at all
        given = (None, None, None, 0.03, 0.04, 0.05, -1.0)[step]
        scales = [renderer.update_pose(weights, reference_weights=against, heat_scale=given)
                  for renderer in (gpu, cpu)]  # fmt: skip
        assert scales[0] == pytest.approx(scales[1], rel=1e-6, abs=1e-12)
        # Both poses differ from the CPU's by their float32 sums' rounding (an ulp of about
        # 1e-7), which the log scale magnifies by 1 / (motion ln 50) at small motions: up to
        # about 6e-5 here, a hundredth of a colour level.
        np.testing.assert_allclose(gpu.heat, cpu.heat, atol=1e-4)
        np.testing.assert_allclose(drawn(gpu)[0], cpu.positions, atol=1e-6)
        if given is None and against is not weights:  # the hottest vertex at the top
            assert gpu.heat.max() == pytest.approx(1.0)
    assert reads == [] and len(maps) == 7  # each heat map the GPU's


def test_given_positions_are_the_cpus_and_the_gpu_takes_over_after(renderers, rng):
    model = grid_rig(rng)
    gpu, cpu = renderers(model, "gpu"), renderers(model, "cpu")
    weights = rng.uniform(0, 1, model.n_targets)
    rest = np.zeros(model.n_targets)
    for renderer in (gpu, cpu):
        renderer.update_pose(weights, reference_weights=rest)
    gpu.update_pose(weights)  # the heat map off: the heat cleared
    assert not gpu.heat.any()
    assert not np.frombuffer(gpu.heat_vbo.read(), np.float32).any()
    np.testing.assert_allclose(gpu.positions, cpu.positions, atol=1e-6)
    # A heat map of positions from elsewhere (a frozen pose: the CPU's), then the GPU's last
    # weights again: posed again, the heat cleared.
    frozen = model.neutral.astype(np.float32)
    gpu.update(frozen, heat=np.full(model.n_vertices, 0.5, np.float32))
    np.testing.assert_array_equal(gpu.positions, frozen)
    assert np.all(gpu.heat == 0.5)
    gpu.update_pose(weights)
    np.testing.assert_allclose(drawn(gpu)[0], cpu.positions, atol=1e-6)
    assert not np.frombuffer(gpu.heat_vbo.read(), np.float32).any()


def test_renderers_of_one_model_share_its_deltas_on_the_gpu(ctx, rng):
    """The split view's uncorrected renderer poses from the same buffers of the deltas; each
    pose stays its own, and the deltas go with the last renderer."""
    from blendatten_app.renderer import Renderer

    model = grid_rig(rng)
    first = Renderer(ctx, model, pose_on="gpu")
    second = Renderer(ctx, model, pose_on="gpu", share_pose_with=first)
    shared = first.gpu_pose.data
    assert second.gpu_pose.data is shared and shared.users == 2
    exact = lambda w: model.neutral + (model.deltas @ w).reshape(-1, 3)  # noqa: E731
    a, b = rng.uniform(0, 1, model.n_targets), rng.uniform(0, 1, model.n_targets)
    first.update_pose(a)
    second.update_pose(b)
    np.testing.assert_allclose(drawn(first)[0], exact(a), atol=1e-6)
    np.testing.assert_allclose(drawn(second)[0], exact(b), atol=1e-6)
    first.release()
    assert shared.users == 1 and shared._resources
    second.update_pose(a)
    np.testing.assert_allclose(drawn(second)[0], exact(a), atol=1e-6)
    second.release()
    assert shared.users == 0 and not shared._resources


def test_gpu_poses_check_their_weights(renderers, rng):
    gpu = renderers(grid_rig(rng), "gpu")
    with pytest.raises(ValueError, match="12 targets"):
        gpu.update_pose(np.ones(3))


class FakeContext:
    def __init__(self, version=450, renderer="NVIDIA H100/PCIe/SSE2", block=2**31):
        self.version_code = version
        self.info = {"GL_RENDERER": renderer, "GL_MAX_SHADER_STORAGE_BLOCK_SIZE": block,
                     "GL_MAX_COMPUTE_WORK_GROUP_COUNT": (65535, 65535, 65535)}  # fmt: skip


def test_where_poses_are_blended(ctx, rng, monkeypatch):
    from blendatten_app.gpu_pose import POSE_DEVICE_VARIABLE, pose_device

    model = grid_rig(rng)
    monkeypatch.delenv(POSE_DEVICE_VARIABLE, raising=False)
    device, why = pose_device(ctx, model)  # llvmpipe: the CPU blends faster than it does
    assert device == "cpu" and "software renderer" in why
    assert pose_device(ctx, model, "gpu")[0] == "gpu"
    assert pose_device(FakeContext(), model) == ("gpu", "NVIDIA H100/PCIe/SSE2")
    monkeypatch.setenv(POSE_DEVICE_VARIABLE, "cpu")
    assert pose_device(FakeContext(), model) == ("cpu", "asked for")
    monkeypatch.setenv(POSE_DEVICE_VARIABLE, "GPU ")
    assert pose_device(ctx, model)[0] == "gpu"
    monkeypatch.setenv(POSE_DEVICE_VARIABLE, "fast")
    with pytest.raises(SetupError, match=f"{POSE_DEVICE_VARIABLE}='fast'"):
        pose_device(ctx, model)
    monkeypatch.delenv(POSE_DEVICE_VARIABLE)
    device, why = pose_device(FakeContext(version=410), model)
    assert device == "cpu" and "OpenGL 4.1 has no compute shaders" in why
    small = FakeContext(block=4 * model.deltas.nnz - 4)
    device, why = pose_device(small, model)
    assert device == "cpu" and "buffers" in why
    faceless = BlendshapeModel(model.neutral, model.deltas, model.names)
    assert pose_device(FakeContext(), faceless)[0] == "cpu"
    for software in ("llvmpipe (LLVM 15.0.6, 256 bits)", "Google SwiftShader",
                     "D3D12 (Microsoft Basic Render Driver)", "Software Rasterizer"):  # fmt: skip
        assert pose_device(FakeContext(renderer=software), model)[0] == "cpu"


def test_a_renderer_whose_gpu_runs_out_of_memory_blends_on_the_cpu(ctx, rng, monkeypatch):
    """A real GL_OUT_OF_MEMORY (moderngl makes the buffer and only sets the error): the GPU's
    buffers go, and the CPU blends."""
    from blendatten_app import gpu_pose
    from blendatten_app.renderer import Renderer

    make, made = gpu_pose.GpuModel._buffer, []

    def buffer(self, data=None, *, reserve=0):
        made.append(1)
        if len(made) == 3:
            return self.keep(self.ctx.buffer(reserve=2**40))
        return make(self, data, reserve=reserve)

    monkeypatch.setattr(gpu_pose.GpuModel, "_buffer", buffer)
    model = grid_rig(rng)
    renderer = Renderer(ctx, model, pose_on="gpu")
    monkeypatch.undo()
    try:
        assert len(made) >= 3  # the third failed
        assert renderer.pose_device == "cpu" and "GL_OUT_OF_MEMORY" in renderer.pose_device_reason
        weights = rng.uniform(0, 1, model.n_targets)
        renderer.update_pose(weights)
        exact = model.neutral + (model.deltas @ weights).reshape(-1, 3)
        np.testing.assert_allclose(renderer.positions, exact, atol=1e-6)
    finally:
        renderer.release()


def test_the_posing_tool_poses_on_the_gpu_when_told_to(monkeypatch):
    """Engaged slider drags, markers and a box selection, with the pose on the GPU."""
    from blendatten_app import gpu_pose
    from blendatten_app.gui import state as edits
    from blendatten_app.gui.window import HeadlessHost
    from blendatten_app.renderer import heat_values
    from gui_driver import Driver

    from blendatten_core.resources import default_model

    monkeypatch.setenv(gpu_pose.POSE_DEVICE_VARIABLE, "gpu")
    reads = []
    read = gpu_pose.GpuPose.read_positions
    monkeypatch.setattr(gpu_pose.GpuPose, "read_positions",
                        lambda self: reads.append(1) or read(self))  # fmt: skip
    face = default_model()
    host = HeadlessHost(face, size=(900, 700))
    try:
        app, driver = host.app, Driver(host)
        driver.frames(2)
        assert app.scene.renderer.pose_device == "gpu"
        app.edit(edits.set_selection, Selection.from_vertices(np.arange(0, face.n_vertices, 301)))
        app.action_toggle_attenuation()
        driver.frames(1)
        slider = face.names.index("jawOpen")
        reads.clear()  # opening framed the face on the pose read back
        for value in np.linspace(0.1, 0.8, 8):
            app.edit(edits.set_slider, face, slider, value, merge="drag")
            driver.frames(1)
        assert reads == []
        exact = face.neutral + (face.deltas @ app.applied).reshape(-1, 3)
        np.testing.assert_allclose(app.scene.positions, exact, atol=1e-6)
        assert app.applied[slider] != app.posing.state.sliders[slider]  # corrected
        # The split view's uncorrected half poses the sliders from the same deltas on the GPU;
        # a heat map's poses are the CPU's, and the GPU's again after.
        app.set_view(split=True)
        driver.frames(2)
        scene = app.scene
        assert scene.uncorrected.gpu_pose.data is scene.renderer.gpu_pose.data
        asked = face.neutral + (face.deltas @ app.posing.state.sliders).reshape(-1, 3)
        np.testing.assert_allclose(scene.uncorrected.positions, asked, atol=1e-6)
        # The split view's heat: both halves on the uncorrected motion's scale, on the GPU.
        reads.clear()  # the checks above read the poses back
        app.set_view(heat_map=True)
        app.edit(edits.set_slider, face, slider, 0.3, merge="drag")
        driver.frames(2)
        reference = face.neutral + (face.deltas @ app.posing.heat_reference).reshape(-1, 3)
        for renderer, weights in ((scene.uncorrected, app.posing.state.sliders),
                                  (scene.renderer, app.applied)):  # fmt: skip
            pose = face.neutral + (face.deltas @ weights).reshape(-1, 3)
            expected = heat_values(pose, reference, scene._uncorrected_scale)
            np.testing.assert_allclose(renderer.heat, expected, atol=1e-4)
        assert scene.uncorrected.heat.max() == pytest.approx(1.0)
        assert reads == []
        app.set_view(split=False)
        driver.frames(2)
        assert scene.renderer.heat.max() > 0
        app.set_view(heat_map=False)
        app.edit(edits.set_slider, face, slider, 0.4, merge="drag")
        driver.frames(2)
        assert not scene.renderer.heat.any()
        exact = face.neutral + (face.deltas @ app.applied).reshape(-1, 3)
        np.testing.assert_allclose(scene.positions, exact, atol=1e-6)
        # A box over the middle of the view selects what it sees of the GPU's pose.
        app.action_toggle_attenuation()
        driver.frames(1)
        centre = np.array(app.size) / 2
        driver.drag(tuple(centre - 60), tuple(centre + 60))
        assert len(app.posing.state.selection.vertices) > 0
    finally:
        host.close()


def test_a_gpu_pose_that_fails_halfway_releases_what_it_made(ctx, rng, monkeypatch):
    import moderngl
    from blendatten_app.gpu_pose import GpuPose

    model = grid_rig(rng)
    made, released = [], []
    make = ctx.buffer

    def buffer(*args, **kwargs):
        if len(made) == 6:
            raise moderngl.Error("out of memory")
        made.append(make(*args, **kwargs))
        release = made[-1].release
        made[-1].release = lambda: released.append(1) or release()
        return made[-1]

    positions, normals = ctx.buffer(reserve=12 * model.n_vertices), ctx.buffer(reserve=12)
    monkeypatch.setattr(ctx, "buffer", buffer)
    with pytest.raises(moderngl.Error, match="out of memory"):
        GpuPose(ctx, model, positions, normals)
    monkeypatch.undo()
    assert len(made) == 6 and len(released) == 6
    positions.release()
    normals.release()


def test_offscreen_contexts_ask_for_compute_shaders_and_settle_for_less(monkeypatch):
    """OpenGL 4.3 where the driver has it (llvmpipe does), else 3.3 as before."""
    import moderngl
    from blendatten_app.renderer import create_offscreen_context

    ctx = create_offscreen_context()
    try:
        assert ctx.version_code >= 430
    finally:
        ctx.release()
    asked, make = [], moderngl.create_standalone_context

    def only_33(*args, require=None, **kwargs):
        asked.append(require)
        if require >= 430:
            raise Exception("OpenGL 4.3 is not supported")
        return make(*args, require=require, **kwargs)

    monkeypatch.setattr(moderngl, "create_standalone_context", only_33)
    create_offscreen_context().release()
    assert asked == [430, 330]
