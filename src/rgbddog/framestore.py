"""Per-frame arrays of a long sequence kept on disk, so that memory does not grow with its length.

A `FrameStore` is a temporary folder of .npy files, one per named array of F rows (F = the sequence's
frames; each row one frame's values, e.g. (43, 3) joints). Arrays are built by appending rows as they
come (`append`, then `finish`), or made whole and filled (`empty`); either way the caller gets a
memory-mapped (F, ...) array that reads and writes like any numpy array.

Why `blocks` and `release`: the pages of a memory-mapped file that a process has touched count in its
resident memory (RSS) for as long as the file stays mapped, so reading a whole mapped array row by row
would end with all of it resident, as if it were in memory. Code that walks an array over the whole
sequence goes `BLOCK` rows at a time and hands the touched pages back after each block (`release`:
madvise(MADV_DONTNEED); the data stays in the file and the page cache), so at most a block of each
array is resident at a time. On systems without madvise, `release` does nothing: still correct, only
not bounded.

The folder is removed when the store is garbage-collected or `close`d (and at interpreter exit); a
killed process leaves it in the system's temporary folder. Disk: about 10 KB per frame for `predict`
(1 GB for an hour at 30 frames/s).
"""
from __future__ import annotations

import mmap
import shutil
import tempfile
import weakref
from pathlib import Path

import numpy as np

#: rows handled at a time by code that walks a whole stored array
BLOCK = 1024


class FrameStore:
    """Named (F, ...) arrays in .npy files under a temporary folder (see the module doc)."""

    def __init__(self, prefix: str = "rgbddog-frames-"):
        self.dir = Path(tempfile.mkdtemp(prefix=prefix))
        self._open: dict[str, tuple] = {}           # name -> (file, row shape, dtype, rows so far)
        self._finalizer = weakref.finalize(self, shutil.rmtree, str(self.dir), True)

    def _path(self, name: str) -> Path:
        return self.dir / f"{name}.npy"

    def append(self, name: str, rows) -> None:
        """Append (n, ...) rows to the array `name` (its row shape and dtype set by the first rows)."""
        rows = np.ascontiguousarray(rows)
        if name not in self._open:
            f = open(self.dir / f"{name}.raw", "wb")
            self._open[name] = (f, rows.shape[1:], rows.dtype, 0)
        f, shape, dtype, n = self._open[name]
        if rows.shape[1:] != shape:
            raise ValueError(f"{name}: rows of shape {rows.shape[1:]}, not {shape}")
        f.write(rows.astype(dtype, copy=False).tobytes())
        self._open[name] = (f, shape, dtype, n + len(rows))

    def finish(self, name: str, row_shape: tuple = (), dtype=np.float64) -> np.ndarray:
        """The rows appended to `name` as a read-only (F, ...) memory-mapped array (F = 0, of row_shape and
        dtype, when nothing was appended)."""
        if name not in self._open:
            return np.zeros((0,) + tuple(row_shape), dtype)
        f, shape, dtype, n = self._open.pop(name)
        f.close()
        raw = self.dir / f"{name}.raw"
        if n == 0:
            return np.zeros((0,) + shape, dtype)
        return np.memmap(raw, dtype=dtype, mode="r", shape=(n,) + shape)

    def empty(self, name: str, shape: tuple, dtype=np.float64, fill=None) -> np.ndarray:
        """A new writable (F, ...) memory-mapped array, filled with `fill` (block by block) unless None
        (zeros). F = 0 gives an ordinary empty array."""
        if shape[0] == 0:
            return np.zeros(shape, dtype)
        arr = np.lib.format.open_memmap(self._path(name), mode="w+", dtype=dtype, shape=tuple(shape))
        if fill is not None:
            for s in blocks(len(arr)):
                arr[s] = fill
                release(arr)
        return arr

    def close(self) -> None:
        """Remove the folder now (arrays still mapped stay readable until dropped, on Linux)."""
        for f, *_ in self._open.values():
            f.close()
        self._open.clear()
        self._finalizer()


def blocks(n: int, size: int | None = None):
    """slice(0, size), slice(size, 2 size), ... covering range(n); size None: BLOCK."""
    size = size or BLOCK
    for start in range(0, n, size):
        yield slice(start, min(start + size, n))


def _mapping(arr):
    """The mmap.mmap under a memory-mapped array or a view of one, else None."""
    seen = 0
    while arr is not None and seen < 16:
        if isinstance(arr, mmap.mmap):
            return arr
        m = getattr(arr, "_mmap", None)
        if isinstance(m, mmap.mmap):
            return m
        arr = getattr(arr, "base", None)
        seen += 1
    return None


def release(*arrays) -> None:
    """Hand back the resident pages of memory-mapped arrays (their data stays in the file); arrays in
    memory are left alone. Call after a block of a stored array was read or written."""
    advice = getattr(mmap, "MADV_DONTNEED", None)
    for a in arrays:
        m = _mapping(a)
        if m is not None and advice is not None and not m.closed:
            try:
                m.madvise(advice)
            except (OSError, ValueError):
                pass


def block_rows(*arrays, size: int | None = None):
    """Walk equally long arrays together `size` (None: BLOCK) rows at a time: yields (slice, (block of
    each array, in memory)), releasing the mapped ones after each block."""
    n = len(arrays[0])
    for s in blocks(n, size):
        yield s, tuple(np.array(a[s]) for a in arrays)
        release(*arrays)
