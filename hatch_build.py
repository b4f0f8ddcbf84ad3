"""The editable install's import name for the app.

The posing tool's code lives in the top-level ``app/`` folder but installs as ``blendatten_app``
(pyproject.toml's ``sources``): a top-level package named ``app`` would shadow, or be shadowed by,
any other ``app`` on the path (an ``app.py`` in the working folder broke ``python -m``).  Hatch
cannot make an editable install of a renamed package (its exact mode refuses a ``sources``
rename, its plain mode only adds folders to ``sys.path``), so for editable installs this hook adds
a small import finder that serves ``blendatten_app`` from ``app/`` in the checkout, live.
"""

from __future__ import annotations

import tempfile
from pathlib import Path

from hatchling.builders.hooks.plugin.interface import BuildHookInterface

FINDER = '''"""Serves blendatten_app from the checkout (blendatten's editable install)."""

import importlib.abc
import importlib.util
import sys

APP = {app!r}


class _Finder(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path=None, target=None):
        if name != "blendatten_app":
            return None  # its submodules are found on its __path__, the checkout's app/
        return importlib.util.spec_from_file_location(
            name, APP + "/__init__.py", submodule_search_locations=[APP]
        )


if not any(isinstance(finder, _Finder) for finder in sys.meta_path):
    sys.meta_path.append(_Finder())
'''


class CustomBuildHook(BuildHookInterface):
    def initialize(self, version: str, build_data: dict) -> None:
        if self.target_name != "wheel" or version != "editable":
            return
        folder = Path(tempfile.mkdtemp(prefix="blendatten-editable-"))
        app = str(Path(self.root, "app").resolve())
        (folder / "_blendatten_app_finder.py").write_text(FINDER.format(app=app))
        (folder / "_blendatten_app.pth").write_text("import _blendatten_app_finder\n")
        build_data["force_include_editable"] = {
            str(folder / "_blendatten_app_finder.py"): "_blendatten_app_finder.py",
            str(folder / "_blendatten_app.pth"): "_blendatten_app.pth",
        }
