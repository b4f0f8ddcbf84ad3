#!/usr/bin/env python3
"""Set everything up and run blendatten or its tests, on a machine with only python3.

    python3 make.py run [ARGS...]    set up, then run `blendatten ARGS...` (the posing tool)
    python3 make.py test [ARGS...]   set up, then run ruff and the whole test suite (pytest ARGS...)

Set-up: the Debian/Ubuntu packages the GL and window tests need (installed with apt when run as
root; otherwise the exact command is printed and nothing else happens), a virtual environment in
.venv, and the project installed there in editable mode with its extras; for the tests also the
Khronos glTF-Validator (.tools) and Blender as a module (.venv-blender).  Each step is skipped
when already done.  Standard library only: this runs before anything is installed.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent
VENV = ROOT / ".venv"
PYTHON = VENV / "bin" / "python"
# EGL + Mesa's software rasteriser for offscreen rendering, Xvfb for real windows in tests,
# the X client libraries that imgui-bundle loads, node/npm for the glTF validator.
SYSTEM_PACKAGES = {
    "run": ["libegl1", "libgl1", "libgl1-mesa-dri", "libx11-6", "libxext6"],
    "test": ["libegl1", "libgl1", "libgl1-mesa-dri", "libx11-6", "libxext6", "xvfb",
             # what Blender as a module (bpy) loads, for the tests that import into Blender
             "libxrender1", "libxfixes3", "libxi6", "libxkbcommon0", "libsm6"],
}  # fmt: skip
EXTRAS = {"run": "gui", "test": "test"}
#: The Khronos glTF-Validator (npm), which the tests run on every GLB the project writes.
VALIDATOR = "gltf-validator@2.0.0-dev.3.10"
TOOLS = ROOT / ".tools"


def say(message: str) -> None:
    print(f"[make] {message}", flush=True)


def missing_debian_packages(packages: list[str]) -> list[str]:
    if shutil.which("dpkg-query") is None:
        return []  # not Debian-like: trust the machine
    missing = []
    for package in packages:
        result = subprocess.run(
            ["dpkg-query", "-W", "-f=${Status}", package], capture_output=True, text=True
        )
        if "install ok installed" not in result.stdout:
            missing.append(package)
    return missing


def venv_works() -> bool:
    try:
        import ensurepip  # noqa: F401  (Debian's python3 lacks it without python3-venv)
        import venv  # noqa: F401
    except ImportError:
        return False
    return True


def ensure_system_packages(task: str) -> None:
    packages = list(SYSTEM_PACKAGES[task])
    if task == "test" and shutil.which("npm") is None:
        packages += ["nodejs", "npm"]
    if not VENV.exists() and not venv_works():
        packages.append(f"python3.{sys.version_info.minor}-venv")
    missing = missing_debian_packages(packages)
    if not missing:
        return
    command = ["apt-get", "install", "-y", "--no-install-recommends", *missing]
    if os.geteuid() != 0:
        say("these system packages are missing; install them, then run this again:")
        print(f"    sudo apt-get update && sudo {' '.join(command)}")
        sys.exit(1)
    say(f"installing system packages: {' '.join(missing)}")
    env = dict(os.environ, DEBIAN_FRONTEND="noninteractive")
    subprocess.run(["apt-get", "update", "-q"], check=True, env=env)
    subprocess.run(command, check=True, env=env)


def ensure_venv(task: str) -> None:
    if not PYTHON.exists():
        say(f"creating {VENV.relative_to(ROOT)}")
        subprocess.run([sys.executable, "-m", "venv", str(VENV)], check=True)
    extra = EXTRAS[task]
    # What the install follows from: the metadata and the hook that makes the editable finder.
    sources = b"".join((ROOT / name).read_bytes() for name in ("pyproject.toml", "hatch_build.py"))
    digest = hashlib.sha256(sources).hexdigest()[:16]
    stamp = VENV / f".installed-{extra}"
    if stamp.exists() and stamp.read_text() == digest:
        return
    say(f"installing blendatten[{extra}] into {VENV.relative_to(ROOT)}")
    pip = [str(PYTHON), "-m", "pip", "--disable-pip-version-check", "-q"]
    subprocess.run([*pip, "install", "--upgrade", "pip"], check=True)
    subprocess.run([*pip, "install", "-e", f"{ROOT}[{extra}]"], check=True)
    stamp.write_text(digest)


def ensure_validator() -> Path | None:
    """The validator's node modules, installed once (the tests that use it call this); None
    where npm is missing."""
    modules = TOOLS / "node_modules"
    if (modules / "gltf-validator" / "package.json").exists():
        return modules
    if shutil.which("npm") is None:
        return None
    say(f"installing {VALIDATOR} into {TOOLS.relative_to(ROOT)}")
    TOOLS.mkdir(exist_ok=True)
    command = ["npm", "install", "--prefix", str(TOOLS), "--no-audit", "--no-fund", "--silent"]
    subprocess.run([*command, VALIDATOR], check=True, stdout=subprocess.DEVNULL)
    return modules


#: Blender as a Python module, for the tests that read what blendatten writes into Blender: its
#: own environment (it pins its numpy), only where its wheels exist (CPython 3.11).
BLENDER = "bpy==5.0.1"
BLENDER_VENV = ROOT / ".venv-blender"
#: What blendatten_core needs beside bpy's numpy (the Blender extension's tests).
BLENDER_EXTRAS = ("scipy==1.13.1", "threadpoolctl==3.5.0")  # as app/extension.py bundles
BLENDER_STAMP = " ".join((BLENDER, *BLENDER_EXTRAS, "blendatten editable"))


def ensure_blender() -> Path | None:
    """The Python of the environment with Blender as a module, installed once (the tests that use
    it call this); None where no wheel of it exists for this Python."""
    python = BLENDER_VENV / "bin" / "python"
    stamp = BLENDER_VENV / ".installed"
    if stamp.exists() and stamp.read_text() == BLENDER_STAMP:
        return python
    if sys.version_info[:2] != (3, 11):
        return None
    say(f"installing {BLENDER} into {BLENDER_VENV.relative_to(ROOT)} (about 370 MB, once)")
    if not python.exists():
        subprocess.run([sys.executable, "-m", "venv", str(BLENDER_VENV)], check=True)
    pip = [str(python), "-m", "pip", "--disable-pip-version-check", "-q"]
    subprocess.run([*pip, "install", BLENDER], check=True, stdout=subprocess.DEVNULL)
    # The extension's own needs beside it (numpy stays the one bpy brought), and the project
    # itself, live from the checkout, as Blender's Python imports it.
    numpy = subprocess.run([str(python), "-c", "import numpy; print(numpy.__version__)"],
                           check=True, capture_output=True, text=True).stdout.strip()  # fmt: skip
    subprocess.run([*pip, "install", *BLENDER_EXTRAS, f"numpy=={numpy}"], check=True,
                   stdout=subprocess.DEVNULL)  # fmt: skip
    subprocess.run([*pip, "install", "--no-deps", "-e", str(ROOT)], check=True,
                   stdout=subprocess.DEVNULL)  # fmt: skip
    stamp.write_text(BLENDER_STAMP)
    return python


def run(args: list[str]) -> int:
    ensure_system_packages("run")
    ensure_venv("run")
    # The BLAS thread limit is set by every entry point itself (blendatten_core/threads.py).
    return subprocess.run([str(VENV / "bin" / "blendatten"), *args]).returncode


def test(args: list[str]) -> int:
    """The suite; the glTF validator and Blender are installed by the first test that needs
    each (tests/conftest.py), so that ``make.py test -k X`` fetches only what X uses."""
    ensure_system_packages("test")
    ensure_venv("test")
    say("ruff")
    lint = subprocess.run([str(PYTHON), "-m", "ruff", "check", str(ROOT)])
    if lint.returncode != 0:
        return lint.returncode
    say("pytest")
    return subprocess.run([str(PYTHON), "-m", "pytest", *args], cwd=ROOT).returncode


def main() -> int:
    tasks = {"run": run, "test": test}
    if len(sys.argv) < 2 or sys.argv[1] not in tasks:
        print(__doc__.strip())
        return 2
    return tasks[sys.argv[1]](sys.argv[2:])


if __name__ == "__main__":
    sys.exit(main())
