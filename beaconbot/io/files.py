"""Output files and folders that never lose or mix data.

- `atomic_open(path)`: write to a temporary file of a unique name in the same folder
  (`tempfile.mkstemp`), fsync, rename into place: a crash or a kill never leaves a
  half-written file, and two writers never share a temporary name.
- `OutputFolder(path, own)`: an output folder checked and claimed BEFORE anything is
  simulated -- not a regular file, not a dangling link, no regular file on the way to it,
  creatable and writable -- locked for this run (`flock` on the folder itself: a second
  run into the same folder is refused, with the reason, instead of interleaving its
  bytes), and cleared of the files an earlier run left there (`own`: the names this kind
  of run writes), so the folder holds one run's outputs. A problem is one
  `OutputPathError` line (exit status 2).
"""

from __future__ import annotations

import contextlib
import json
import math
import errno
import fcntl
import os
import tempfile
from pathlib import Path

from beaconbot.errors import BeaconbotError

_UMASK = os.umask(0)
os.umask(_UMASK)


class OutputPathError(BeaconbotError):
    """An output folder that cannot be used: which, and why."""


@contextlib.contextmanager
def atomic_open(path: Path, mode: str = "w"):
    """A file object to write `path` through a uniquely named temporary file, renamed
    into place when the block ends without an error (removed if it raises)."""
    path = Path(path)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        text = "b" not in mode
        with os.fdopen(fd, mode, **({"encoding": "utf-8", "newline": "\n"} if text else {})) as f:
            yield f
            f.flush()
            os.fsync(f.fileno())
        os.chmod(tmp, 0o666 & ~_UMASK)       # as open() would have made it (mkstemp: 0600)
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise


def atomic_write_text(path: Path, text: str) -> None:
    with atomic_open(path) as f:
        f.write(text)


def unique_temp(path: Path, suffix: str = "") -> Path:
    """A unique temporary name beside `path` (`.NAME.XXXXXXXX.tmp` + suffix: an encoder
    that picks its format by extension gets suffix ".mp4"), for writers that take a file
    name (the rerun recording, the MP4 encoder); the caller renames it into place."""
    fd, tmp = tempfile.mkstemp(dir=Path(path).parent, prefix=f".{Path(path).name}.",
                               suffix=".tmp" + suffix)
    os.close(fd)
    os.chmod(tmp, 0o666 & ~_UMASK)
    return Path(tmp)


def finite_json(obj):
    """obj with every non-finite float (NaN, +-inf) replaced by None, recursively through
    dicts, lists and tuples; numpy scalars become Python numbers."""
    if isinstance(obj, dict):
        return {k: finite_json(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [finite_json(v) for v in obj]
    if hasattr(obj, "item") and getattr(obj, "shape", None) == ():     # numpy scalar
        obj = obj.item()
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    return obj


def strict_json(obj, **kw) -> str:
    """json.dumps of `finite_json(obj)` that refuses NaN (the JSON standard has none:
    a missing value is null), with a final newline."""
    return json.dumps(finite_json(obj), allow_nan=False, **kw) + "\n"


def _why_unusable(out: Path) -> str | None:
    """Why `out` cannot be an output folder, found without writing anything, or None."""
    if out.is_symlink() and not out.exists():
        return "is a dangling link"
    if out.exists() and not out.is_dir():
        return "exists and is not a folder"
    for parent in out.absolute().parents:
        if parent.is_symlink() and not parent.exists():
            return f"{parent} is a dangling link"
        if parent.exists() and not parent.is_dir():
            return f"{parent} is a file, not a folder"
    base = out if out.exists() else next(p for p in out.absolute().parents if p.exists())
    if not os.access(base, os.W_OK | os.X_OK):
        return "not writable" if base == out else f"cannot create it: {base} is not writable"
    return None


class OutputFolder:
    """An output folder claimed for one run (see the module docstring); use it as a
    context manager, or call `claim()` and `release()`. own: the file names this run
    writes (earlier copies are removed when the folder is claimed)."""

    def __init__(self, path, own: tuple[str, ...] = ()):
        """path: the folder; own: the file names (or glob patterns such as "case_*.png")
        this kind of run writes there."""
        self.path, self.own = Path(path), tuple(own)
        self._lock = None

    def check(self) -> "OutputFolder":
        """Refuse an unusable folder, writing nothing (call it before simulating)."""
        why = _why_unusable(self.path)
        if why is not None:
            raise OutputPathError(f"--out {self.path}: {why}")
        return self

    def claim(self) -> "OutputFolder":
        out = self.path
        self.check()
        try:
            out.mkdir(parents=True, exist_ok=True)
            fd = os.open(out, os.O_RDONLY | os.O_DIRECTORY)    # the folder itself is locked
        except OSError as err:
            raise OutputPathError(f"--out {out}: cannot write there ({err.strerror})") from None
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError as err:
            os.close(fd)
            if err.errno in (errno.EAGAIN, errno.EACCES):
                raise OutputPathError(f"--out {out}: another beaconbot run is writing to this "
                                      "folder; wait for it or choose another") from None
            raise OutputPathError(f"--out {out}: cannot lock it ({err.strerror})") from None
        self._lock = fd
        if not os.access(out, os.W_OK):
            self.release()
            raise OutputPathError(f"--out {out}: not writable")
        self._clear()
        return self

    def _clear(self) -> None:
        """Remove what an earlier run of this kind left (and stale temporary files)."""
        for name in self.own:
            for old in self.path.glob(name):
                if old.is_file() or old.is_symlink():
                    with contextlib.suppress(FileNotFoundError):
                        old.unlink()
            for tmp in self.path.glob(f".{name}.*.tmp*"):
                with contextlib.suppress(OSError):
                    tmp.unlink()

    def release(self) -> None:
        if self._lock is not None:
            fcntl.flock(self._lock, fcntl.LOCK_UN)
            os.close(self._lock)
            self._lock = None

    def __enter__(self) -> "OutputFolder":
        return self.claim()

    def __exit__(self, *exc) -> None:
        self.release()


__all__ = ["atomic_open", "atomic_write_text", "unique_temp", "OutputFolder",
           "OutputPathError"]
