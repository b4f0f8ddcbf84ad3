"""The set-up script: what it installs, and what it says when it may not install."""

import importlib.util
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture
def make():
    spec = importlib.util.spec_from_file_location("make_script", ROOT / "make.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_without_root_it_prints_the_apt_command_and_stops(make, monkeypatch, capsys):
    monkeypatch.setattr(make.os, "geteuid", lambda: 1000)
    monkeypatch.setattr(make, "missing_debian_packages", lambda packages: ["xvfb", "libegl1"])
    with pytest.raises(SystemExit) as stop:
        make.ensure_system_packages("test")
    assert stop.value.code == 1
    out = capsys.readouterr().out
    assert (
        "sudo apt-get update && sudo apt-get install -y --no-install-recommends xvfb libegl1" in out
    )


def test_it_asks_for_what_the_tests_and_the_tool_need(make, monkeypatch):
    asked = []
    monkeypatch.setattr(
        make, "missing_debian_packages", lambda packages: asked.extend(packages) or []
    )
    monkeypatch.setattr(make.shutil, "which", lambda name: None)  # no npm on this machine
    make.ensure_system_packages("test")
    assert {"libegl1", "libgl1", "libgl1-mesa-dri", "xvfb", "nodejs", "npm"} <= set(asked)
    asked.clear()
    make.ensure_system_packages("run")
    assert "xvfb" not in asked and "libegl1" in asked


def test_without_a_command_it_explains_itself(make, monkeypatch, capsys):
    monkeypatch.setattr(make.sys, "argv", ["make.py"])
    assert make.main() == 2
    assert "python3 make.py test" in capsys.readouterr().out
