"""Atomic writes: a file (a temporary file beside the target, then a rename) or a whole output folder
(`output_folder`: a locked temporary folder beside it, then a rename).

A killed or failed write never leaves half a file, or half a folder, under the final name.
"""
from __future__ import annotations

import io
import os
import tempfile
from pathlib import Path
from typing import Callable


def atomic_write(path: str | os.PathLike, write: Callable[[io.BufferedWriter], None]) -> Path:
    """Call ``write(f)`` on a binary temp file in the target folder, then rename it to `path`."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as f:
            write(f)
        os.chmod(tmp, 0o666 & ~_umask())   # mkstemp makes 0600; give the usual permissions
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def atomic_write_text(path: str | os.PathLike, text: str) -> Path:
    return atomic_write(path, lambda f: f.write(text.encode()))


def atomic_write_lines(path: str | os.PathLike, lines) -> Path:
    """`atomic_write_text` of "".join(lines) without building it: the lines (str, each with its own
    newline) are encoded and written as they come, so a long recording's CSV or BVH takes no memory."""
    def write(f):
        for line in lines:
            f.write(line.encode())
    return atomic_write(path, write)


def atomic_savez(path: str | os.PathLike, **arrays) -> Path:
    """np.savez_compressed to `path` (no pickled objects: plain arrays only)."""
    import numpy as np
    return atomic_write(path, lambda f: np.savez_compressed(f, **arrays))


# ---------------------------------------------------------------- whole output folders

#: The file that marks a folder as a finished rgbddog output (what wrote it, when, with which options).
MARKER = "rgbddog.json"


def pid_alive(pid: int) -> bool:
    """Whether a process with this pid runs on this machine (for lock and temp files of dead runs)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:                 # someone else's live process
        return True
    except OSError:
        return False
    return True


def _lock_path(out: Path) -> Path:
    return out.parent / f".{out.name}.lock"


def _take_lock(out: Path) -> Path:
    """A lock file beside `out` holding our pid (O_EXCL). A lock whose process is gone (kill -9) is taken
    over, and that run's temporary folders are removed: only a lock holder writes them."""
    import shutil
    from .errors import InputError
    lock = _lock_path(out)
    for _ in range(2):
        try:
            fd = os.open(lock, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644)
        except FileExistsError:
            try:
                pid = int(lock.read_text().strip() or 0)
            except (OSError, ValueError):
                pid = 0
            if pid and pid_alive(pid):
                raise InputError(f"another rgbddog run (pid {pid}) is writing '{out}': wait for it, or choose "
                                 f"another --out (remove {lock} if no such run exists)") from None
            lock.unlink(missing_ok=True)           # stale: its run died
            continue
        with os.fdopen(fd, "w") as f:
            f.write(str(os.getpid()))
        for stale in out.parent.glob(f".{out.name}.*.tmp"):
            shutil.rmtree(stale, ignore_errors=True)
        return lock
    raise InputError(f"cannot lock '{out}' (lock file {lock}); remove it if no rgbddog run is writing there")


def _marked_files(out: Path) -> list[str]:
    """The names MARKER says its run wrote (MARKER itself included); [] without a readable MARKER."""
    import json
    try:
        files = json.loads((out / MARKER).read_text()).get("files", [])
    except (OSError, ValueError, AttributeError):
        return []
    return [str(f) for f in files] + [MARKER] if isinstance(files, list) else []


def check_output_folder(path: str | os.PathLike, overwrite: bool = False, ours: tuple[str, ...] = ()) -> Path:
    """Refuse an output folder before any work: a file in the way, an unwritable parent, or a non-empty
    folder without `overwrite`. With `overwrite`, only what rgbddog wrote may be replaced: every entry
    must be one MARKER lists, or among `ours` (names earlier versions wrote, before MARKER). Returns the
    path."""
    from .errors import InputError
    out = Path(path)
    if out.exists() and not out.is_dir():
        raise InputError(f"--out '{out}' is a file, not a folder: choose a folder name")
    parent = out.parent if str(out.parent) else Path(".")
    try:
        parent.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise InputError(f"cannot create the folder for --out '{out}': {e.strerror}") from None
    if not os.access(parent, os.W_OK | os.X_OK):
        raise InputError(f"cannot write into '{parent}' (permission denied): choose another --out")
    entries = sorted(p.name for p in out.iterdir()) if out.is_dir() else []
    if entries and not overwrite:
        raise InputError(f"--out '{out}' is not empty ({', '.join(entries[:3])}{', ...' if len(entries) > 3 else ''}): "
                         "pass --overwrite to replace an earlier rgbddog output, or choose a new folder")
    other = [e for e in entries if e not in set(ours) | set(_marked_files(out))]
    if other:
        raise InputError(f"--out '{out}' holds files rgbddog did not write ({', '.join(other[:3])}): "
                         "--overwrite replaces only rgbddog outputs; move them or choose a new folder")
    return out


class output_folder:
    """Write a whole output folder as one transaction:

        with output_folder("out/pred", overwrite=False, info={...}) as tmp:
            ...write files under tmp...

    `check_output_folder` first; then a lock beside the folder (a second run into it is refused), the
    files go to a hidden temporary folder beside it, MARKER is written last, and the temporary folder
    is renamed to `path` (an earlier output, with `overwrite`, is replaced whole: none of its files
    stay). An error or a kill leaves `path` as it was; a killed run's leftovers are removed by the next
    run into the same folder."""

    def __init__(self, path, overwrite: bool = False, info: dict | None = None, ours: tuple[str, ...] = ()):
        self.out = check_output_folder(path, overwrite, ours)
        self.info = dict(info or {})
        self.lock = self.tmp = None

    def __enter__(self) -> Path:
        self.lock = _take_lock(self.out)
        self.tmp = Path(tempfile.mkdtemp(dir=self.out.parent, prefix=f".{self.out.name}.", suffix=".tmp"))
        return self.tmp

    def __exit__(self, exc_type, exc, tb):
        import json
        import shutil
        import time
        try:
            if exc_type is None:
                files = sorted(p.name for p in self.tmp.iterdir())
                atomic_write_text(self.tmp / MARKER, json.dumps(
                    {"complete": True, "written_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())}
                    | self.info | {"files": files}, indent=1, default=str) + "\n")
                os.chmod(self.tmp, 0o777 & ~_umask())
                old = None
                if self.out.exists():
                    old = self.out.parent / f".{self.out.name}.old-{os.getpid()}.tmp"
                    os.replace(self.out, old)
                os.replace(self.tmp, self.out)
                if old is not None:
                    shutil.rmtree(old, ignore_errors=True)
        finally:
            if self.tmp is not None and self.tmp.exists():
                shutil.rmtree(self.tmp, ignore_errors=True)
            if self.lock is not None:
                self.lock.unlink(missing_ok=True)
        return False


def _umask() -> int:
    umask = os.umask(0)
    os.umask(umask)
    return umask
