"""``blendatten blender-extension OUT.zip``: blendatten as a Blender extension (Blender 4.2 and
newer), one zip to drag into Blender or install from disk.

The zip holds ``blender_manifest.toml``, an ``__init__.py`` that registers
:mod:`blendatten_app.blender`, and, under ``wheels/``, the wheels Blender installs for the
extension: blendatten's own (the core and the Blender module, pure Python, written here from the
installed packages) and scipy's and threadpoolctl's for Blender's Python (numpy comes with
Blender).  scipy is chosen for the oldest numpy a supported Blender bundles.
"""

from __future__ import annotations

import base64
import hashlib
import io
import subprocess
import sys
import tempfile
import zipfile
from pathlib import Path

from blendatten_core.errors import InputError, SetupError

#: Blender 4.2 to 5.0 run Python 3.11.
BLENDER_PYTHON = "3.11"
#: The newest scipy that takes the numpy Blender 4.2 bundles (1.24): it asks for 1.22.4 or newer.
SCIPY = "scipy==1.13.1"
THREADPOOLCTL = "threadpoolctl==3.5.0"
#: Blender's platform names and the wheel tags pip may choose for each.
PLATFORMS = {
    "linux-x64": ("manylinux_2_28_x86_64", "manylinux_2_27_x86_64", "manylinux_2_17_x86_64",
                  "manylinux2014_x86_64"),
    "windows-x64": ("win_amd64",),
    "macos-arm64": ("macosx_14_0_arm64", "macosx_12_0_arm64", "macosx_11_0_arm64"),
    "macos-x64": ("macosx_14_0_x86_64", "macosx_12_0_x86_64", "macosx_10_9_x86_64"),
}  # fmt: skip
ENTRY = '''"""blendatten: hold points while shape keys move, drag points and the keys follow."""


def register():
    from blendatten_app import blender

    blender.register()


def unregister():
    from blendatten_app import blender

    blender.unregister()
'''


def add_command(commands) -> None:
    command = commands.add_parser(
        "blender-extension",
        help="build the Blender extension zip (Blender 4.2 and newer)",
        description="Build the Blender extension (Blender 4.2 and newer): drag the zip into "
        "Blender, or Edit > Preferences > Get Extensions > Install from Disk.",
    )
    command.add_argument("out", metavar="OUT.zip")
    command.add_argument(
        "--platform", action="append", choices=sorted(PLATFORMS), dest="platforms",
        help="the platforms to bundle scipy for (repeat; default: this machine's)",
    )  # fmt: skip
    command.add_argument(
        "--wheels", metavar="DIR",
        help="take scipy's and threadpoolctl's wheels from DIR instead of downloading them",
    )  # fmt: skip
    command.set_defaults(handler=run)


def run(args) -> int:
    from blendatten_core.io.files import check_output_path, write_atomic

    out = Path(args.out)
    if out.suffix.lower() != ".zip":
        raise InputError(out, "the extension must be a .zip file")
    check_output_path(out)
    platforms = args.platforms or [this_platform()]
    data = build(platforms, Path(args.wheels) if args.wheels else None)
    write_atomic(out, lambda file: file.write(data), binary=True)
    print(f"wrote {out} ({len(data) / 1e6:.1f} MB; {', '.join(platforms)}): drag it into "
          "Blender, or Preferences > Get Extensions > Install from Disk")  # fmt: skip
    return 0


def this_platform() -> str:
    machine = "arm64" if "arm" in _machine() or "aarch64" in _machine() else "x64"
    system = {"linux": "linux", "win32": "windows", "darwin": "macos"}.get(sys.platform, "linux")
    return f"{system}-{machine}"


def _machine() -> str:
    import platform

    return platform.machine().lower()


def build(platforms: list[str], wheels: Path | None = None) -> bytes:
    """The extension zip's bytes."""
    from blendatten_core import __version__

    with tempfile.TemporaryDirectory() as folder:
        bundled = []
        for platform in platforms:
            bundled += _third_party_wheels(platform, wheels, Path(folder))
        ours = f"blendatten-{__version__}-py3-none-any.whl"
        files = {f"wheels/{ours}": own_wheel(__version__)}
        for path in dict.fromkeys(bundled):
            files[f"wheels/{path.name}"] = path.read_bytes()
        files["blender_manifest.toml"] = manifest(__version__, platforms, list(files)).encode()
        files["__init__.py"] = ENTRY.encode()
        buffer = io.BytesIO()
        with zipfile.ZipFile(buffer, "w", zipfile.ZIP_DEFLATED) as archive:
            for name, data in files.items():
                archive.writestr(name, data)
        return buffer.getvalue()


def manifest(version: str, platforms: list[str], files: list[str]) -> str:
    wheels = "\n".join(f'  "./{name}",' for name in files if name.startswith("wheels/"))
    listed = ", ".join(f'"{platform}"' for platform in platforms)
    return f'''schema_version = "1.0.0"
id = "blendatten"
version = "{version}"
name = "Blendatten"
tagline = "Hold points while shape keys move; drag a point, the keys follow"
maintainer = "The blendatten developers"
type = "add-on"
tags = ["Animation", "Rigging"]
blender_version_min = "4.2.0"
license = ["SPDX:MIT"]
platforms = [{listed}]
wheels = [
{wheels}
]
'''


def own_wheel(version: str) -> bytes:
    """blendatten's wheel for Blender: the core (with the embedded face) and the Blender module,
    from the installed packages; the posing tool's GL and UI modules left out."""
    import blendatten_app

    import blendatten_core
    from blendatten_core.resources import default_face_path

    core = Path(blendatten_core.__file__).parent
    app = Path(blendatten_app.__file__).parent
    files: dict[str, bytes] = {}
    for path in sorted(core.rglob("*.py")):
        files[f"blendatten_core/{path.relative_to(core).as_posix()}"] = path.read_bytes()
    face = default_face_path()
    files["blendatten_core/_resources/default_face.glb"] = face.read_bytes()
    readme = face.with_name("README.md")
    if readme.exists():
        files["blendatten_core/_resources/README.md"] = readme.read_bytes()
    files["blendatten_app/__init__.py"] = (app / "__init__.py").read_bytes()
    for path in sorted((app / "blender").rglob("*.py")):
        files[f"blendatten_app/blender/{path.relative_to(app / 'blender').as_posix()}"] = (
            path.read_bytes()
        )
    info = f"blendatten-{version}.dist-info"
    files[f"{info}/METADATA"] = (
        f"Metadata-Version: 2.1\nName: blendatten\nVersion: {version}\n"
        "Summary: blendatten's core and its Blender extension\nLicense: MIT\n"
    ).encode()
    files[f"{info}/WHEEL"] = (
        b"Wheel-Version: 1.0\nGenerator: blendatten\nRoot-Is-Purelib: true\nTag: py3-none-any\n"
    )
    record = [f"{name},sha256={_digest(data)},{len(data)}" for name, data in files.items()]
    files[f"{info}/RECORD"] = ("\n".join([*record, f"{info}/RECORD,,"]) + "\n").encode()
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w", zipfile.ZIP_DEFLATED) as archive:
        for name, data in files.items():
            archive.writestr(name, data)
    return buffer.getvalue()


def _digest(data: bytes) -> str:
    return base64.urlsafe_b64encode(hashlib.sha256(data).digest()).rstrip(b"=").decode()


def _third_party_wheels(platform: str, wheels: Path | None, folder: Path) -> list[Path]:
    """scipy's and threadpoolctl's wheels for Blender's Python on ``platform``: from ``wheels``
    (a folder), else downloaded with pip."""
    tags = PLATFORMS[platform]
    if wheels is not None:
        if not wheels.is_dir():
            raise InputError(wheels, "not a folder of wheels")
        python = "cp" + BLENDER_PYTHON.replace(".", "")
        found = []
        for requirement in (SCIPY, THREADPOOLCTL):
            name, version = requirement.split("==")
            matches = [
                path for path in wheels.glob(f"{name}-{version}-*.whl")
                if "py3-none-any" in path.name
                or (python in path.name and any(tag in path.name for tag in tags))
            ]  # fmt: skip
            if not matches:
                raise InputError(wheels, f"no {name} {version} wheel for Python {BLENDER_PYTHON} "
                                         f"on {platform}")  # fmt: skip
            found.append(sorted(matches)[0])
        return found
    target = folder / platform
    command = [sys.executable, "-m", "pip", "download", "--quiet", "--disable-pip-version-check",
               "--only-binary=:all:", "--no-deps", "--python-version", BLENDER_PYTHON,
               "--dest", str(target), SCIPY, THREADPOOLCTL]  # fmt: skip
    for tag in tags:
        command += ["--platform", tag]
    result = subprocess.run(command, capture_output=True, text=True)
    if result.returncode != 0:
        last = (result.stderr.strip().splitlines() or ["pip failed"])[-1]
        raise SetupError(f"could not download scipy for Blender on {platform} ({last}); "
                         "give --wheels DIR")  # fmt: skip
    return sorted(target.glob("*.whl"))
