"""Reading the .npz model files a user may point at (pose prior, shape model) with one-line errors.

`read_npz` never unpickles (allow_pickle=False) and turns every way a file can be unusable (missing,
a folder, empty, truncated, not a zip, object arrays that need pickle) into an `InputError` naming the
file and the fix; `array` then checks one entry's shape, dtype and finiteness.
"""
from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from .errors import InputError


def read_npz(path: str | os.PathLike, what: str, fix: str) -> dict[str, np.ndarray]:
    """Every array of an .npz file -> {name: array}; `what` names the file ("pose prior"), `fix` says what
    to do about a bad one ("rebuild it with ...")."""
    path = Path(path)
    if path.is_dir():
        raise InputError(f"{what} '{path}' is a folder, not an .npz file; {fix}")
    if not path.is_file():
        raise InputError(f"{what} '{path}' not found; {fix}")
    try:
        with open(path, "rb") as fh:
            head = fh.read(4)
    except OSError as e:
        raise InputError(f"cannot read {what} '{path}' ({e.strerror or e}); check its permissions") from None
    if not head:
        raise InputError(f"{what} '{path}' is empty (0 bytes: an interrupted copy or download?); {fix}")
    if head[:2] != b"PK":
        raise InputError(f"{what} '{path}' is corrupt or not an .npz file (no zip header); {fix}")
    try:
        with np.load(path, allow_pickle=False) as f:
            return {k: f[k] for k in f.files}
    except ValueError as e:
        if "pickle" in str(e):
            raise InputError(f"{what} '{path}' holds object arrays, which need pickle, and rgbddog never loads "
                             f"pickles (they can run code); {fix}") from None
        raise InputError(f"{what} '{path}' is corrupt or truncated ({e}); {fix}") from None
    except Exception as e:  # noqa: BLE001 - zipfile, zlib, EOF, memory: the file is not usable as given
        raise InputError(f"{what} '{path}' is corrupt or truncated ({type(e).__name__}: {e}); {fix}") from None


def array(d: dict, key: str, where: str, shape: tuple = None, kind: str = "float", finite: bool = True) -> np.ndarray:
    """d[key], checked: present; `shape` a tuple of sizes, None for any size, or -1 for "any, same as
    elsewhere" (the caller compares); kind "float" (any real number, returned as float64) or "int"
    (integers, returned as int64); finite values. `where` starts the error ("pose prior 'p.npz'")."""
    if key not in d:
        raise InputError(f"{where} has no '{key}' array: not an rgbddog file, or of another version")
    a = d[key]
    ok = a.dtype.kind in ("iu" if kind == "int" else "fiu")
    if not ok:
        raise InputError(f"{where}: '{key}' has dtype {a.dtype}, expected {'integers' if kind == 'int' else 'numbers'}")
    if shape is not None and (a.ndim != len(shape) or any(s is not None and s != n for s, n in zip(shape, a.shape))):
        want = "(" + ", ".join("*" if s is None else str(s) for s in shape) + ("," if len(shape) == 1 else "") + ")"
        raise InputError(f"{where}: '{key}' has shape {a.shape}, expected {want}")
    a = a.astype(np.int64 if kind == "int" else np.float64)
    if finite and kind == "float" and not np.isfinite(a).all():
        raise InputError(f"{where}: '{key}' contains NaN/inf: the file is corrupt")
    return a
