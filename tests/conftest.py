import os
import tempfile
from pathlib import Path

# The posing tool's autosave and recent files go to a folder of the test run, never the user's.
os.environ["BLENDATTEN_STATE_DIR"] = tempfile.mkdtemp(prefix="blendatten-state-")
# The cache of parsed OBJ target sets too.
os.environ["BLENDATTEN_CACHE_DIR"] = tempfile.mkdtemp(prefix="blendatten-cache-")
# Poses blended on the CPU, as on the software renderer, whatever GPU the machine has: the tests
# of the CPU's blender go through renderers; tests of the GPU's ask for it (test_gpu_pose.py).
os.environ["BLENDATTEN_POSE_DEVICE"] = "cpu"

import numpy as np
import pytest
from hypothesis import settings

from blendatten_core.threads import single_blas_thread

single_blas_thread()  # as every entry point does: see blendatten_core/threads.py
settings.register_profile("blendatten", deadline=None, derandomize=True, print_blob=True)
settings.load_profile("blendatten")


def pytest_addoption(parser):
    parser.addoption(
        "--regenerate-goldens",
        action="store_true",
        help="rewrite tests/goldens/*.png from the current renderer instead of comparing",
    )


@pytest.fixture
def regenerate_goldens(request) -> bool:
    return request.config.getoption("--regenerate-goldens")


@pytest.fixture(autouse=True)
def _strict_numerics():
    """Every test runs with floating-point errors raised and a fixed seed."""
    old = np.seterr(all="raise")
    np.random.seed(20050403)
    yield
    np.seterr(**old)


@pytest.fixture
def rng():
    return np.random.default_rng(12345)


@pytest.fixture(scope="session")
def gl_context():
    """One EGL context (Mesa llvmpipe with no GPU) for the whole test session."""
    try:
        import moderngl

        ctx = moderngl.create_standalone_context(backend="egl")
    except Exception as error:  # no EGL library or no usable device
        pytest.skip(f"no EGL context ({error}); install libegl1 libgl1 libgl1-mesa-dri")
    yield ctx
    ctx.release()


@pytest.fixture
def ctx(gl_context):
    """The session's context, checked for GL errors before and after each test."""
    assert gl_context.error == "GL_NO_ERROR"
    yield gl_context
    assert gl_context.error == "GL_NO_ERROR"


@pytest.fixture(scope="session")
def xvfb_display():
    """A virtual X display for real windows (Debian's xvfb, which the test command installs).
    Xvfb picks a free display number itself and writes it to a pipe once it accepts clients
    (``-displayfd``), so the tests never race its start or another server's number."""
    import select
    import shutil
    import subprocess

    if shutil.which("Xvfb") is None:
        if os.environ.get("CI"):
            pytest.fail("Xvfb is not installed (python3 make.py test installs it)")
        pytest.skip("Xvfb is not installed (apt-get install xvfb)")
    read, write = os.pipe()
    log = tempfile.TemporaryFile()
    server = subprocess.Popen(
        ["Xvfb", "-displayfd", str(write), "-screen", "0", "1600x1000x24", "-nolisten", "tcp"],
        stdout=subprocess.DEVNULL,
        stderr=log,
        pass_fds=(write,),
    )
    os.close(write)
    ready, _, _ = select.select([read], [], [], 30.0)
    number = os.read(read, 32).decode().strip() if ready else ""
    if not number:
        server.kill()
        log.seek(0)
        pytest.fail(f"Xvfb did not start: {log.read().decode(errors='replace')[-2000:]}")
    yield f":{number}"
    server.terminate()
    server.wait(timeout=10)
    os.close(read)  # only now: Xvfb writes to it more than once, and a closed pipe is fatal
    log.close()


VALIDATOR_SCRIPT = Path(__file__).parent / "tools" / "validate_gltf.mjs"


def _make():
    """make.py, whose set-up steps (standard library only) install the test tools."""
    import importlib.util

    spec = importlib.util.spec_from_file_location("make", Path(__file__).parents[1] / "make.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _missing(message: str, *, expected: bool) -> None:
    """A tool the tests need cannot be had here: a failure on CI where it is ``expected``,
    else a skip that says why (``pytest -ra`` lists it)."""
    if expected and os.environ.get("CI"):
        pytest.fail(message)
    pytest.skip(message)


@pytest.fixture(scope="session")
def validate():
    """The Khronos glTF-Validator, installed on first use (npm): paths in, reports out."""
    import json
    import shutil
    import subprocess

    node = shutil.which("node")
    modules = _make().ensure_validator() if node else None
    if modules is None:
        _missing("the glTF validator needs node and npm (apt-get install nodejs npm)",
                 expected=True)  # fmt: skip

    def run(*paths: Path) -> list[dict]:
        result = subprocess.run(
            [node, str(VALIDATOR_SCRIPT), *map(str, paths)],
            capture_output=True,
            text=True,
            check=True,
            env={**os.environ, "NODE_PATH": str(modules)},
        )
        return json.loads(result.stdout)

    return run


@pytest.fixture(scope="session")
def blender_python():
    """The Python of Blender as a module, installed on first use into .venv-blender where its
    wheels exist (CPython 3.11), with the project and scipy beside it."""
    import sys

    python = _make().ensure_blender()
    if python is None:
        _missing(f"Blender as a module has no wheel for Python {sys.version_info[0]}."
                 f"{sys.version_info[1]} (bpy 5.0.1 is for 3.11)", expected=False)  # fmt: skip
    return python


@pytest.fixture(scope="session")
def blender(blender_python):
    """``blender(script, *args)`` runs a Python script with Blender as a module and returns what
    it prints as JSON on its last line."""
    import json
    import subprocess

    python = blender_python

    def run(script: str, *args) -> object:
        result = subprocess.run(
            [str(python), "-c", script, *map(str, args)],
            capture_output=True,
            text=True,
            timeout=300,
        )
        assert result.returncode == 0, result.stderr[-3000:]
        return json.loads(result.stdout.strip().splitlines()[-1])

    return run
