"""Nothing lost: per-instance autosaves, orphans offered until answered, questions before
unsaved work is replaced, and failures that say so once.

A crashed instance is simulated in-process by dropping its lock without removing its files, as
the kernel does for a killed process; tests/test_gui_files.py kills real windows too.
"""

import itertools
import json
import os
import subprocess
import sys

import numpy as np
import pytest
from blendatten_app.gui import state as edits
from blendatten_app.gui.autosave import Autosave, InstanceLock, find_orphans

from blendatten_core.resources import default_model


@pytest.fixture
def state_dir(tmp_path, monkeypatch):
    monkeypatch.setenv("BLENDATTEN_STATE_DIR", str(tmp_path / "state"))
    monkeypatch.setenv("BLENDATTEN_AUTOSAVE_DELAY", "0")
    return tmp_path / "state"


@pytest.fixture
def hosts():
    """Posing tools that autosave and offer orphans, as a person's window does."""
    from blendatten_app.gui.window import HeadlessHost

    made = []

    def make(model=None):
        host = HeadlessHost(model or default_model(), size=(1280, 800), interactive=True)
        made.append(host)
        return host

    yield make
    for host in made:
        host.close()


def edit_and_autosave(host, value=0.5, slider=3):
    app = host.app
    app.edit(edits.set_slider, app.posing.model, slider, value)
    host.frame()  # the autosave is due at once (delay 0)
    assert app.files.autosave.path.exists()
    return json.loads(app.files.autosave.path.read_text())


def crash(host):
    """The process dies: its locks go (its own and those of orphans it was offering), its files
    stay."""
    host.app.files.autosave._lock.release()
    for orphan in host.app.files.orphans:
        orphan.release()
    host.app.files.autosave, host.app.files.orphans = None, []  # nothing of it runs again


def autosaves(state_dir):
    return sorted((state_dir / "autosave").glob("*.json"))


def test_closing_the_restore_question_unanswered_keeps_the_work(state_dir, hosts):
    first = hosts()
    saved = edit_and_autosave(first)
    crash(first)
    second = hosts()
    assert second.app.files.restore_offer is not None
    for _ in range(3):
        second.frame()  # the question is on screen
    second.app.files.finish()  # the window is closed without an answer
    assert len(autosaves(state_dir)) == 1
    third = hosts()
    assert third.app.files.restore_offer is not None  # offered again
    third.app.files.restore()
    assert third.app.files.session()["state"] == saved["state"]
    # The crashed run's file is gone; the restored work is in the new run's own autosave.
    assert autosaves(state_dir) == [third.app.files.autosave.path]


def test_two_instances_never_share_or_delete_each_others_autosave(state_dir, hosts):
    a, b = hosts(), hosts()
    b_saved = edit_and_autosave(b, value=0.9, slider=5)
    a.app.files.finish()  # a opens and closes, changing nothing
    assert b.app.files.autosave.path.exists()
    c = hosts()
    assert c.app.files.restore_offer is None  # b is alive: its work is not an orphan
    edit_and_autosave(c, value=0.1, slider=7)
    assert c.app.files.autosave.path != b.app.files.autosave.path
    assert json.loads(b.app.files.autosave.path.read_text()) == b_saved  # c never wrote it
    b_path = b.app.files.autosave.path
    crash(b)
    d = hosts()
    assert [orphan.path for orphan in d.app.files.orphans] == [b_path]  # not c's
    e = hosts()
    assert e.app.files.restore_offer is None  # d holds the orphan while it offers it
    d.app.files.restore()
    assert d.app.files.session()["state"] == b_saved["state"]


def test_a_start_offers_every_orphan_one_at_a_time(state_dir, hosts):
    crashed = []
    for value in (0.2, 0.4):
        host = hosts()
        crashed.append(edit_and_autosave(host, value=value))
        crash(host)
    host = hosts()
    assert len(host.app.files.orphans) == 2
    host.app.files.restore_later()
    host.app.files.discard_orphan()
    assert len(autosaves(state_dir)) == 1 and not host.app.files.orphans


def test_nothing_changes_the_document_while_the_question_is_open(state_dir, hosts, tmp_path):
    from blendatten_core.io import write_glb

    first = hosts()
    saved = edit_and_autosave(first)
    orphan_path = first.app.files.autosave.path
    crash(first)
    write_glb(tmp_path / "other.glb", default_model())
    second = hosts()
    document = second.app.posing.state
    second.app.files.dropped([str(tmp_path / "other.glb")])  # while Restore? is open
    for _ in range(3):
        second.frame()
    assert second.app.posing.state is document and second.app.files.source.model is None
    assert json.loads(orphan_path.read_text()) == saved  # the crashed work, untouched
    second.app.files.restore()
    assert second.app.files.session()["state"] == saved["state"]
    second.frame()  # the drop waits no more: the restored work is unsaved, so it asks
    assert (
        second.app.files.question is not None and second.app.files.question.verb == "open other.glb"
    )
    second.app.files.answer("cancel")
    assert second.app.files.session()["state"] == saved["state"]


def test_opening_over_unsaved_work_asks_save_discard_or_cancel(state_dir, hosts, tmp_path):
    from blendatten_core.io import write_glb

    write_glb(tmp_path / "other.glb", default_model())
    host = hosts()
    app = host.app
    app.edit(edits.set_slider, app.posing.model, 2, 0.7)
    work = app.posing.state
    assert not app.files.open_model(tmp_path / "other.glb")
    host.frame()
    assert app.files.question.verb == "open other.glb"
    app.files.answer("cancel")
    assert app.posing.state is work and app.files.unsaved  # nothing replaced, still unsaved
    app.files.open_model(tmp_path / "other.glb")
    app.files.answer("save")  # never saved: asks where first
    assert app.files.prompt is not None and app.files.source.model is None
    action = app.files.prompt.action
    app.files.prompt = None
    action(str(tmp_path / "work.json"))
    assert (tmp_path / "work.json").exists()
    assert app.files.source.model == str((tmp_path / "other.glb").resolve())
    app.edit(edits.set_slider, app.posing.model, 2, 0.3)
    app.files.open_session(tmp_path / "work.json")
    app.files.answer("discard")
    assert app.files.session_path == tmp_path / "work.json"
    assert app.posing.state.sliders[2] == pytest.approx(0.7)


def test_quitting_without_saving_is_a_choice_and_removes_the_autosave(state_dir, hosts):
    host = hosts()
    edit_and_autosave(host)
    host.app.request_quit()
    assert host.app.files.confirm_quit and not host.app.should_exit
    host.app.files.answer("discard")
    assert host.app.should_exit
    host.app.files.finish()
    assert autosaves(state_dir) == []


def test_saved_work_needs_no_autosave(state_dir, hosts, tmp_path):
    host = hosts()
    edit_and_autosave(host)
    assert host.app.files.save_session(tmp_path / "s.json")
    assert not host.app.files.autosave.path.exists()  # the session has it
    host.app.files.finish()
    assert autosaves(state_dir) == [] and not list((state_dir / "autosave").glob("*.lock"))


def test_temporaries_of_killed_writes_are_cleaned_up_at_the_next_start(state_dir):
    folder = state_dir / "autosave"
    folder.mkdir(parents=True)
    for k in range(16):
        (folder / f".1234-dead{k:02d}.json.abc{k}").write_text("{half")
    live = Autosave(None, folder=folder, delay=0)
    live.save({"blendatten_session": 1}, object())
    in_flight = folder / f".{live.path.name}.xyz"
    in_flight.write_text("{being written")
    orphans = find_orphans(folder)
    assert orphans == []
    assert [path.name for path in folder.glob(".*")] == [in_flight.name]  # the live owner's
    live.close(keep=False)


class Clock:
    """Time that the test steps (no waiting on the wall clock)."""

    def __init__(self):
        self.now = 1000.0

    def __call__(self) -> float:
        return self.now


def test_autosave_waits_for_its_delay_after_the_last_change(tmp_path):
    clock = Clock()
    autosave = Autosave(None, folder=tmp_path, delay=2.0, clock=clock)
    first, second = object(), object()
    autosave.changed(first)
    clock.now += 1.9
    assert not autosave.due()
    autosave.changed(second)  # still the same pending change: the delay runs from the first
    clock.now += 0.2
    assert autosave.due()
    assert autosave.save({"blendatten_session": 1}, second) is None and autosave.path.exists()
    assert not autosave.due()


def test_a_failing_autosave_says_so_once_and_backs_off(tmp_path):
    blocked = tmp_path / "not-a-folder"
    blocked.write_text("a file where the folder should be")
    clock = Clock()
    autosave = Autosave(None, folder=blocked / "autosave", delay=0, clock=clock)
    key = object()
    autosave.changed(key)
    assert autosave.due()
    messages, tries, pauses = [], 0, []
    for _ in range(6000):  # a minute and a half of frames at 60 fps
        clock.now += 1 / 60
        if autosave.due():
            tries += 1
            pauses.append(clock.now)
            messages.append(autosave.save({"blendatten_session": 1}, key))
    said = [message for message in messages if message]
    assert len(said) == 1 and str(blocked / "autosave") in said[0]  # said once, naming it
    assert autosave.failing and 5 <= tries <= 10  # not every frame: 1 s, 2 s, 4 s ... 60 s
    gaps = [b - a for a, b in itertools.pairwise(pauses)]
    assert all(later >= earlier - 1e-9 for earlier, later in itertools.pairwise(gaps))


def test_the_tool_keeps_working_when_the_state_folder_is_a_file(tmp_path, monkeypatch, hosts):
    blocked = tmp_path / "state-file"
    blocked.write_text("not a folder")
    monkeypatch.setenv("BLENDATTEN_STATE_DIR", str(blocked))
    monkeypatch.setenv("BLENDATTEN_AUTOSAVE_DELAY", "0")
    host = hosts()
    app = host.app
    app.edit(edits.set_slider, app.posing.model, 1, 0.5)
    host.frame()
    assert "cannot autosave into" in app.files.warning
    assert app.files.save_session(
        tmp_path / "s.json"
    )  # the recent list cannot be written: no matter
    assert app.error == ""
    app.files.finish()


def test_recent_files_survive_a_malformed_list(state_dir, tmp_path):
    from blendatten_app.gui.session import recent_files, remember_recent

    state_dir.mkdir(parents=True)
    for content in ('{"recent": null}', "[1, 2]", '{"recent": [3, "", null]}', "{bad"):
        (state_dir / "recent.json").write_text(content)
        assert recent_files() == []
        remember_recent(tmp_path / "a.json")
        assert recent_files() == [str((tmp_path / "a.json").resolve())]


def test_autosaves_are_written_with_fsync(state_dir, monkeypatch):
    calls = []
    real = os.fsync
    monkeypatch.setattr(os, "fsync", lambda fd: (calls.append(fd), real(fd))[1])
    autosave = Autosave(None, folder=state_dir / "autosave", delay=0)
    autosave.save({"blendatten_session": 1}, object())
    assert len(calls) >= 2  # the file, then its folder
    autosave.close(keep=False)


def test_the_lock_is_the_owner(tmp_path):
    path = tmp_path / "x.lock"
    first, second = InstanceLock(path), InstanceLock(path)
    assert first.acquire() and not second.acquire()
    first.release()
    assert second.acquire()
    second.release(remove=True)
    assert not path.exists()


def test_scripted_runs_never_touch_other_autosaves(state_dir, xvfb_display, hosts, tmp_path):
    first = hosts()
    saved = edit_and_autosave(first)
    orphan = first.app.files.autosave.path
    crash(first)
    before = orphan.stat().st_mtime_ns
    env = {**os.environ, "DISPLAY": xvfb_display, "BLENDATTEN_STATE_DIR": str(state_dir)}
    for extra in ([], ["--session", str(tmp_path / "none.json")]):
        result = subprocess.run(
            [sys.executable, "-m", "blendatten_app.cli", "--frames", "3", "--screenshot",
             str(tmp_path / "x.png"), *extra],
            capture_output=True, text=True, env=env, timeout=120,
        )  # fmt: skip
        assert result.returncode == 0, result.stderr
        assert autosaves(state_dir) == [orphan] and orphan.stat().st_mtime_ns == before
    assert json.loads(orphan.read_text()) == saved
    third = hosts()
    assert third.app.files.restore_offer is not None  # still offered to a person
    np.testing.assert_equal(third.app.files.restore_offer.path, orphan)
