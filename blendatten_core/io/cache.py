"""The cache of parsed OBJ target sets: a second load of the same files reads one NPZ entry
instead of parsing every OBJ.

Where: ``$BLENDATTEN_CACHE_DIR``, else ``$XDG_CACHE_HOME/blendatten``, else
``~/.cache/blendatten``; deleting the folder (or any file in it) clears it.

Keying: one entry per target set, ``obj-<hash>.npz``, the hash of the set's identity (the
resolved paths of the neutral and of every target file, in order, and the reader's options such
as ``--delta``).  The entry holds the model as read (before any unit is applied) in the NPZ form
(:func:`blendatten_core.io.npz.npz_arrays`, read back by :func:`read_npz`) and a ``cache_meta``
member with the full key: that identity, :data:`FORMAT`, the package version and the size and
modification time (ns) of every file.  An entry is used only when its full key equals the
current one: a file changed since, or another format or version, rebuilds the entry (replacing
it), and another list of files or options is another entry.  Entries are never evicted.

Failures: a cache is never trusted and never fails a load.  A missing, truncated, garbage,
unreadable or mismatched entry is a miss (the files are parsed); a folder that cannot be
created or written stores nothing, silently.  Entries are written atomically (a temporary beside
them, then a rename), so a killed process leaves at most a temporary that is never read (and
that a later store of the same entry removes once it is an hour old).  Files modified less than
:data:`RACY_SECONDS` before a load are not cached: a change within the file system's timestamp
resolution would not change their key.
"""

from __future__ import annotations

import hashlib
import json
import os
import stat
import time
import zipfile
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .. import __version__
from ..model import BlendshapeModel

#: Bump when what a reader produces from the same files changes (parsing, parts, noise rules):
#: entries of other formats are then rebuilt.
FORMAT = 1
#: Files modified this recently (or in the future) are not cached: modification times come in
#: coarse ticks (2 s on FAT), and a rewrite within one tick keeps the key.
RACY_SECONDS = 2.0
#: Temporaries of killed writes older than this are removed when the entry is next written (a
#: younger one may be a concurrent write in progress).
STALE_TEMPORARY_SECONDS = 3600.0


def cache_folder() -> Path | None:
    """The cache folder (see the module documentation), or None where none can be named."""
    folder = os.environ.get("BLENDATTEN_CACHE_DIR")
    if folder:
        return Path(folder)
    xdg = os.environ.get("XDG_CACHE_HOME")
    if xdg and os.path.isabs(xdg):  # the XDG specification ignores relative paths
        return Path(xdg) / "blendatten"
    try:
        return Path.home() / ".cache" / "blendatten"
    except RuntimeError:  # no home folder
        return None


@dataclass(frozen=True)
class CacheKey:
    """Where a target set's entry is (``entry``) and what it must hold (``text``)."""

    entry: Path
    text: str
    racy: bool  # a file changed too recently to be cached


def cache_key(kind: str, files: Sequence[Path], options: dict) -> CacheKey | None:
    """The key of the set read from ``files`` (the neutral first) with ``options``; None when
    there is no cache folder or a file cannot be examined."""
    folder = cache_folder()
    if folder is None:
        return None
    now = time.time_ns()
    try:
        resolved = [str(Path(file).resolve()) for file in files]
        stats = [os.stat(file) for file in resolved]
    except (OSError, RuntimeError):
        return None
    identity = json.dumps([kind, options, resolved])
    text = json.dumps(
        {
            "identity": identity,
            "format": FORMAT,
            "version": __version__,
            "files": [[status.st_size, status.st_mtime_ns] for status in stats],
        }
    )
    slot = hashlib.sha256(identity.encode("utf-8", "surrogateescape")).hexdigest()[:32]
    racy = any(status.st_mtime_ns > now - RACY_SECONDS * 1e9 for status in stats)
    return CacheKey(folder / f"{kind}-{slot}.npz", text, racy)


def load_cached(key: CacheKey) -> BlendshapeModel | None:
    """The model stored under ``key``, or None when there is no usable entry."""
    from .npz import read_npz

    try:
        before = os.stat(key.entry)
        if not stat.S_ISREG(before.st_mode):
            return None
        meta = _meta(key.entry)
        if meta.get("key") != key.text:
            return None
        model = read_npz(key.entry)
        after = os.stat(key.entry)
        if (before.st_ino, before.st_mtime_ns) != (after.st_ino, after.st_mtime_ns):
            return None  # replaced while it was read
        units, units_source = meta["units"]
        up, up_source = meta["up"]
        return model.with_units(units, units_source).with_up(up, up_source)
    except Exception:  # whatever a damaged entry makes fail: a miss, and the files are read
        return None


def store(key: CacheKey, model: BlendshapeModel) -> None:
    """Write ``model`` as the entry of ``key``; nothing (silently) when it cannot be written."""
    from ..errors import InputError
    from .files import temporary_files, write_atomic
    from .npz import npz_arrays

    if key.racy:
        return
    arrays = npz_arrays(model)
    meta = {
        "key": key.text,
        "units": [model.units, model.units_source],
        "up": [model.up, model.up_source],
    }
    arrays["cache_meta"] = np.array(json.dumps(meta))
    try:
        key.entry.parent.mkdir(parents=True, exist_ok=True)
        old = time.time() - STALE_TEMPORARY_SECONDS
        for temporary in temporary_files(key.entry):
            if temporary.stat().st_mtime < old:
                temporary.unlink(missing_ok=True)
        write_atomic(key.entry, lambda file: np.savez(file, **arrays), binary=True)
    except (InputError, OSError):
        pass


def _meta(entry: Path) -> dict:
    """The entry's ``cache_meta`` (a small JSON string), or {} when it is not one."""
    with zipfile.ZipFile(entry) as archive:
        info = archive.getinfo("cache_meta.npy")
        if info.file_size > 1 << 20:
            return {}
        with archive.open(info) as stream:
            stored = np.lib.format.read_array(stream, allow_pickle=False)
    if stored.dtype.kind != "U" or stored.shape != ():
        return {}
    meta = json.loads(str(stored))
    return meta if isinstance(meta, dict) else {}
