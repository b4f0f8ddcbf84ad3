"""Write failures: a full disk, a folder where a file should go, a read-only output folder, an
unlistable target folder.  Each ends in one line naming the path and the reason, exit status 2,
and leaves nothing partial behind; every write is fsynced (the file, then its folder), and a
write killed half-way leaves a temporary that can be found by its name.
"""

import os
import re
import signal
import stat
import subprocess
import sys
from pathlib import Path

import pytest
from blendatten_app.cli import main
from cli_runner import run_batch
from reference import random_model
from test_hostile_inputs import one_line

from blendatten_core.io import write_json, write_npz
from blendatten_core.io.files import staged_folder, temporary_files, write_atomic


def mount_tmpfs(folder: Path, options: str) -> bool:
    """A small tmpfs on ``folder``, where root may mount one."""
    if os.geteuid() != 0:
        return False
    command = ["mount", "-t", "tmpfs", "-o", options, "tmpfs", str(folder)]
    return subprocess.run(command, capture_output=True).returncode == 0


def unmount(folder: Path) -> None:
    subprocess.run(["umount", "-l", str(folder)], capture_output=True)


@pytest.fixture
def full_folder(tmp_path):
    """(folder, run_batch options, the reason a write fails): a filled-up tmpfs where root may
    mount one, else a child whose files may not grow (RLIMIT_FSIZE 0: writes fail EFBIG)."""
    folder = tmp_path / "full"
    folder.mkdir()
    if not mount_tmpfs(folder, "size=256k"):
        yield folder, {"file_size": 0}, "File too large"
        return
    try:
        handle = os.open(folder / "filler", os.O_WRONLY | os.O_CREAT)
        try:
            while True:
                os.write(handle, bytes(4096))
        except OSError:
            pass
        finally:
            os.close(handle)
        yield folder, {}, "No space left on device"
    finally:
        unmount(folder)


@pytest.fixture
def read_only_folder(tmp_path):
    folder = tmp_path / "read-only"
    folder.mkdir()
    if mount_tmpfs(folder, "ro,size=64k"):
        yield folder
        unmount(folder)
    elif os.geteuid() != 0:
        folder.chmod(0o555)
        yield folder
        folder.chmod(0o755)
    else:
        pytest.skip("root here cannot mount a read-only file system")


@pytest.fixture
def inputs(tmp_path, rng):
    folder = tmp_path / "in"
    folder.mkdir()
    write_npz(folder / "rig.npz", random_model(rng, n=20, m=3))
    (folder / "w.json").write_text('{"weights": {"jawOpen": 0.5}}')
    (folder / "sel.json").write_text('{"selection": [{"vertex": 12}]}')
    (folder / "curve.csv").write_text("frame,jawOpen\n0,0\n1,0.5\n")
    return folder


def writing_commands(inputs: Path, out: Path) -> list[list]:
    """All nine commands that write, with their outputs in ``out``."""
    w, sel = inputs / "w.json", inputs / "sel.json"
    return [
        ["convert", inputs / "rig.npz", out / "rig.glb"],
        ["convert", inputs / "rig.npz", out / "rig.npz"],
        ["export", "--weights", w, "--out", out / "posed.obj"],
        ["export", "--weights", w, "--out", out / "posed.ply"],
        ["export", "--weights", w, "--out", out / "posed.glb"],
        ["render", "--weights", w, "--size", "64x64", "--out", out / "pose.png"],
        ["demo", "--size", "64x64", "--out", out / "demo"],
        ["attenuate", "--select", sel, "--weights", w, "--out", out / "out.json"],
        ["attenuate", "--select", sel, "--weights", inputs / "curve.csv", "--out",
         out / "out.csv"],
        ["example", "--out", out],
    ]  # fmt: skip


def test_every_writing_command_on_a_full_disk_fails_in_one_line_and_leaves_nothing(
    inputs, full_folder
):
    folder, limits, reason = full_folder
    before = sorted(folder.iterdir())
    commands = writing_commands(inputs, folder)
    batch = run_batch(commands, **limits)
    assert batch.died is None, f"{batch.died} died: {batch.stderr}"
    for argv, result in zip(commands, batch.results, strict=True):
        line = one_line(result, f": cannot write: {reason}")
        assert f"error: {folder}/" in line, (argv, line)  # names the file it was writing
    assert sorted(folder.iterdir()) == before  # no output, no temporary, no empty demo folder


def test_an_output_that_is_a_directory_is_refused_before_any_work(inputs, tmp_path):
    out = tmp_path / "out"
    for name in ("rig.glb", "posed.obj", "pose.png", "out.json"):
        (out / name).mkdir(parents=True)
    w, sel = inputs / "w.json", inputs / "sel.json"
    commands = [
        ["convert", inputs / "rig.npz", out / "rig.glb"],
        ["export", "--weights", w, "--out", out / "posed.obj"],
        ["render", "--weights", w, "--size", "64x64", "--out", out / "pose.png"],
        ["attenuate", "--select", sel, "--weights", w, "--out", out / "out.json"],
    ]
    batch = run_batch(commands)
    for argv, result in zip(commands, batch.results, strict=True):
        one_line(result, f"{argv[-1]}: is a directory; give a file name")
    assert all(not any(folder.iterdir()) for folder in out.iterdir())


def test_a_read_only_output_folder_is_one_line_and_never_blames_the_rig(inputs, read_only_folder):
    """The demo used to say "the demo needs ARKit target names" for a write error."""
    commands = writing_commands(inputs, read_only_folder)
    commands.append(["demo", "--size", "64x64", "--out", read_only_folder])
    batch = run_batch(commands)
    assert batch.died is None, f"{batch.died} died: {batch.stderr}"
    for result in batch.results:
        line = one_line(result, "the output folder is not writable")
        assert "ARKit" not in line and "interference" not in line
    assert not any(read_only_folder.iterdir())


def test_an_unlistable_target_folder_is_one_line(tmp_path, capsys, monkeypatch):
    (tmp_path / "face.obj").write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n")
    targets = tmp_path / "targets"
    targets.mkdir()
    (targets / "smile.obj").write_text("v 0 0 0\nv 1 0 0\nv 0 2 0\n")
    if os.geteuid() == 0:  # root lists anything: inject the failure
        listing = Path.iterdir

        def iterdir(self):
            if self == targets:
                raise PermissionError(13, "Permission denied", str(self))
            return listing(self)

        monkeypatch.setattr(Path, "iterdir", iterdir)
    else:
        targets.chmod(0)
    try:
        code = main(["info", str(tmp_path / "face.obj"), "--targets", str(targets)])
    finally:
        targets.chmod(0o755)
    assert code == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert lines == [
        f"blendatten: error: {targets}: cannot list the target files: Permission denied"
    ]


def test_writes_are_fsynced_the_file_then_its_folder(tmp_path, monkeypatch):
    synced = []
    fsync = os.fsync

    def spy(handle):
        synced.append(stat.S_IFMT(os.fstat(handle).st_mode))
        fsync(handle)

    monkeypatch.setattr(os, "fsync", spy)
    write_json(tmp_path / "a.json", {"a": 1})
    assert synced == [stat.S_IFREG, stat.S_IFDIR]
    synced.clear()
    with staged_folder(tmp_path / "set") as staging:
        write_json(staging / "b.json", {})
    assert synced[:2] == [stat.S_IFREG, stat.S_IFDIR] and synced[-2:] == [stat.S_IFDIR] * 2
    assert sorted(p.name for p in (tmp_path / "set").iterdir()) == ["b.json"]


def test_a_killed_write_leaves_a_temporary_found_by_its_name(tmp_path):
    target = tmp_path / "out.json"
    code = f"""
import os, signal
from blendatten_core.io.files import write_atomic

def write(file):
    file.write("half")
    file.flush()
    os.kill(os.getpid(), signal.SIGKILL)

write_atomic({str(target)!r}, write)
"""
    child = subprocess.run([sys.executable, "-c", code], capture_output=True)
    assert child.returncode == -signal.SIGKILL
    assert not target.exists()
    (left,) = temporary_files(target)
    assert re.fullmatch(r"\.out\.json\.[a-z0-9_]{8}\.tmp", left.name), left.name
    assert left.read_text() == "half"
    write_atomic(target, lambda file: file.write("{}"))  # a later write is unaffected
    assert target.read_text() == "{}" and temporary_files(target) == [left]


def test_a_failed_staged_folder_leaves_nothing_and_names_the_final_path(tmp_path):
    out = tmp_path / "demo"

    def fail(file):
        raise OSError(28, "No space left on device")

    with pytest.raises(Exception, match=rf"{out}/b.png: cannot write: No space left on device"):
        with staged_folder(out) as staging:
            write_atomic(staging / "a.png", lambda file: file.write("a"))
            write_atomic(staging / "b.png", fail)
    assert list(tmp_path.iterdir()) == []
    out.mkdir()
    (out / "old.txt").write_text("kept")
    with pytest.raises(ValueError, match="stop"):
        with staged_folder(out) as staging:
            write_atomic(staging / "a.png", lambda file: file.write("a"))
            raise ValueError("stop")
    assert [p.name for p in out.iterdir()] == ["old.txt"]  # nothing of the failed set
