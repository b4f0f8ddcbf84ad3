"""The cache of parsed OBJ target sets: keyed by the files, rebuilt whenever it cannot be
trusted, never a reason for a load to fail."""

import os
import time

import numpy as np
import pytest
from rigs import write_obj_rig

from blendatten_core.io import cache, load_model, obj
from blendatten_core.io.files import temporary_files


@pytest.fixture
def folder(tmp_path, monkeypatch):
    """An empty cache folder of this test's own."""
    path = tmp_path / "cache"
    monkeypatch.setenv("BLENDATTEN_CACHE_DIR", str(path))
    return path


def age(paths, seconds=60.0):
    """Set the files' modification times ``seconds`` back (files written just now are not
    cached: a rewrite within the file system's timestamp tick would keep their key)."""
    stamp = time.time() - seconds
    for path in paths:
        os.utime(path, (stamp, stamp))


@pytest.fixture
def rig(tmp_path):
    neutral = write_obj_rig(tmp_path / "rig")
    age([neutral, *neutral.parent.glob("targets/*.obj")])
    return neutral


@pytest.fixture
def parses(monkeypatch):
    """How many times the OBJ files were parsed."""
    calls = []
    parse = obj._parse_targets
    monkeypatch.setattr(obj, "_parse_targets", lambda *a: calls.append(1) or parse(*a))
    return calls


def same(a, b):
    assert a.names == b.names and a.parts == b.parts
    assert np.array_equal(a.neutral, b.neutral) and np.array_equal(a.faces, b.faces)
    assert (a.deltas != b.deltas).nnz == 0
    assert (a.delta_threshold, a.delta_threshold_source) == (
        b.delta_threshold,
        b.delta_threshold_source,
    )
    assert (a.units, a.units_source, a.up, a.up_source) == (
        b.units,
        b.units_source,
        b.up,
        b.up_source,
    )


def flipped(data: bytes) -> bytes:
    """``data`` with a byte of every kilobyte past the headers changed."""
    data = bytearray(data)
    for at in range(4096, len(data) - 4096, 1024):
        data[at] ^= 0x55
    return bytes(data)


def entries(folder):
    return sorted(folder.glob("obj-*.npz"))


def test_a_second_load_reads_the_cache(rig, folder, parses):
    first = load_model(rig)
    assert len(parses) == 1 and len(entries(folder)) == 1
    second = load_model(rig)
    assert len(parses) == 1  # not parsed again
    same(first, second)
    assert second.units == "cm" and second.units_source.startswith("guessed")
    assert load_model(rig, units="mm").units == "mm"  # the entry holds the model before units
    assert len(parses) == 1


def test_the_key_is_every_file_and_the_options(rig, folder, parses):
    reference = load_model(rig)
    target = rig.parent / "targets" / "jawOpen.obj"
    # The same bytes, a new time: parsed again, and the entry replaced (one per set of files).
    target.write_bytes(target.read_bytes())
    age([target], 30)
    load_model(rig)
    assert len(parses) == 2 and len(entries(folder)) == 1
    load_model(rig)
    assert len(parses) == 2
    # A target more, the delta flag, another glob: other sets, parsed and cached apart.
    extra = rig.parent / "targets" / "zzz.obj"
    extra.write_bytes(target.read_bytes())
    age([extra])
    assert load_model(rig).n_targets == 29 and len(parses) == 3
    load_model(rig, delta=True)
    load_model(rig, targets=rig.parent / "targets" / "eye*.obj")
    assert len(parses) == 5 and len(entries(folder)) == 4
    extra.unlink()
    same(load_model(rig), reference)
    assert len(parses) == 5


def test_files_changed_just_now_are_not_cached(tmp_path, folder, parses):
    neutral = write_obj_rig(tmp_path / "rig")
    load_model(neutral)
    load_model(neutral)
    assert len(parses) == 2 and not entries(folder)


@pytest.mark.parametrize(
    "damage",
    [
        lambda entry: entry.write_bytes(entry.read_bytes()[: entry.stat().st_size // 2]),
        lambda entry: entry.write_bytes(b"garbage" * 1000),
        lambda entry: entry.write_bytes(b""),
        lambda entry: entry.write_bytes(flipped(entry.read_bytes())),
        lambda entry: (entry.unlink(), os.mkfifo(entry)),
        lambda entry: (entry.unlink(), entry.mkdir()),
    ],
    ids=["truncated", "garbage", "empty", "bit flips", "a fifo", "a folder"],
)
def test_a_damaged_entry_is_rebuilt(rig, folder, parses, damage, capsys):
    reference = load_model(rig)
    damage(entries(folder)[0])
    same(load_model(rig), reference)
    assert len(parses) == 2
    assert capsys.readouterr() == ("", "")  # and nothing said about it
    if entries(folder)[0].is_file():
        same(load_model(rig), reference)  # rebuilt: read from the cache again
        assert len(parses) == 2


def test_an_entry_of_other_files_is_not_trusted(rig, tmp_path, folder, parses):
    other = write_obj_rig(tmp_path / "other", scale=1.0)
    age([other, *other.parent.glob("targets/*.obj")])
    load_model(other)
    wrong = entries(folder)[0]
    reference = load_model(rig)
    right = next(entry for entry in entries(folder) if entry != wrong)
    right.write_bytes(wrong.read_bytes())  # its name, the contents of another set
    same(load_model(rig), reference)
    assert len(parses) == 3


def test_a_cache_that_cannot_be_written_stores_nothing(rig, tmp_path, monkeypatch, parses):
    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    monkeypatch.setenv("BLENDATTEN_CACHE_DIR", str(blocker / "cache"))
    reference = load_model(rig)
    same(load_model(rig), reference)
    assert len(parses) == 2


def test_a_missing_cache_folder_is_made(rig, tmp_path, monkeypatch, parses):
    monkeypatch.setenv("BLENDATTEN_CACHE_DIR", str(tmp_path / "a" / "b"))
    load_model(rig)
    load_model(rig)
    assert len(parses) == 1 and entries(tmp_path / "a" / "b")


def test_a_killed_write_leaves_no_entry(rig, folder, parses, monkeypatch):
    def killed(file, **arrays):
        file.write(b"PK\x03\x04 half an archive")
        raise KeyboardInterrupt

    with monkeypatch.context() as patch:
        patch.setattr(cache.np, "savez", killed)
        with pytest.raises(KeyboardInterrupt):
            load_model(rig)
    assert not entries(folder) and not list(folder.iterdir())
    # A temporary a SIGKILL left is never read, and removed by a later write once old.
    files = [rig, *sorted(rig.parent.glob("targets/*.obj"))]
    key = cache.cache_key("obj", files, {"delta": False})
    left = key.entry.parent / f".{key.entry.name}.abcd1234.tmp"
    left.write_bytes(b"PK\x03\x04 half an archive")
    age([left], 2 * cache.STALE_TEMPORARY_SECONDS)
    load_model(rig)
    assert entries(folder) == [key.entry] and not temporary_files(key.entry)


def test_the_cache_folder(monkeypatch, tmp_path):
    monkeypatch.setenv("BLENDATTEN_CACHE_DIR", str(tmp_path / "mine"))
    assert cache.cache_folder() == tmp_path / "mine"
    monkeypatch.delenv("BLENDATTEN_CACHE_DIR")
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert cache.cache_folder() == tmp_path / "xdg" / "blendatten"
    monkeypatch.setenv("XDG_CACHE_HOME", "relative/path")  # ignored, as the specification says
    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    assert cache.cache_folder() == tmp_path / "home" / ".cache" / "blendatten"
