"""Predicted joints as other pose tools' track files: Anipose's 3D CSV and DeepLabCut's 2D CSV / H5.

Input is a folder written by `rgbddog predict` (joints3d.csv, joints2d.csv; io.joints_csv). Joint names are
the dataset's 43 (body.skeleton.JOINT_NAMES), in that order.

- Anipose 3D CSV (what `anipose triangulate` writes): per joint <j>_x, _y, _z, _error, _ncams, _score,
  then M_00..M_22 (identity), center_0..center_2 (zeros), fnum. Coordinates in our camera frame (x right,
  y down, z forward) in mm (default) or m. We have no reprojection error: _error is the refinement's
  per-frame fit_loss (joints3d.csv, metres) in the same length unit, 0 without a refinement; NaN on
  flagged frames and for non-finite joints (Anipose's filters drop points whose error is NaN).
  _ncams = 1; _score = our joint score. fnum = the recording's frame number.
- DeepLabCut 2D (what `analyze_videos` writes): columns (scorer, bodyparts, coords) with coords
  x, y, likelihood (full-image pixels, our score); the index is the frame number, one row per frame from 0
  to the last one (frames predict did not write are NaN rows, so row k is video frame k). `.csv` has three
  header rows and the index as first column; `.h5` is that DataFrame under key "df_with_missing"
  (pandas + PyTables: pip install 'rgbddog[export]').
"""
from __future__ import annotations

import tempfile
from pathlib import Path

import numpy as np

from ..body.skeleton import JOINT_NAMES
from ..errors import InputError
from ..files import atomic_write, atomic_write_text
from .joints_csv import read_joints2d, read_table

FORMATS = ("anipose", "dlc")
UNITS = {"mm": 1000.0, "m": 1.0}
_EXTRA_HELP = "pip install 'rgbddog[export]'"


def _fmt(v: float) -> str:
    """A CSV number; NaN as an empty field (as pandas writes it and reads it back)."""
    return f"{v:.10g}" if np.isfinite(v) else ""


def anipose_csv_text(frames, joints_m, score, fit_loss=None, flagged=None, units: str = "mm") -> str:
    """Anipose 3D CSV text. frames (F,) int, joints_m (F, 43, 3) camera frame metres, score (F, 43),
    fit_loss (F,) metres or None, flagged (F,) bool or None; units 'mm' or 'm' for x, y, z and error."""
    if units not in UNITS:
        raise InputError(f"units '{units}' unknown; use one of {', '.join(UNITS)}")
    k = UNITS[units]
    frames, xyz, score = np.asarray(frames), np.asarray(joints_m, float) * k, np.asarray(score, float)
    n = len(frames)
    error = np.zeros(n) if fit_loss is None else np.asarray(fit_loss, float) * k
    if flagged is not None:
        error = np.where(np.asarray(flagged) > 0, np.nan, error)
    ok = np.isfinite(xyz).all(-1)                                           # (F, 43)
    per = np.stack([xyz[..., 0], xyz[..., 1], xyz[..., 2], np.where(ok, error[:, None], np.nan),
                    np.where(ok, 1.0, np.nan), np.where(ok, score, np.nan)], -1)   # (F, 43, 6)
    head = [f"{j}_{c}" for j in JOINT_NAMES for c in ("x", "y", "z", "error", "ncams", "score")]
    head += [f"M_{i}{j}" for i in range(3) for j in range(3)] + [f"center_{i}" for i in range(3)] + ["fnum"]
    tail = ",".join(_fmt(v) for v in list(np.eye(3).reshape(-1)) + [0.0, 0.0, 0.0])
    rows = [",".join(head)] + [",".join(_fmt(v) for v in p.reshape(-1)) + f",{tail},{int(f)}"
                               for f, p in zip(frames, per)]
    return "\n".join(rows) + "\n"


def dense_rows(frames, uv, score):
    """Rows 0..last frame: frames (F,) int, uv (F, 43, 2), score (F, 43) -> (index (N,), uv (N, 43, 2),
    score (N, 43)), NaN where predict wrote no frame."""
    frames = np.asarray(frames, int)
    if (frames < 0).any() or len(np.unique(frames)) != len(frames):
        raise InputError("joints2d.csv has negative or repeated frame numbers; rerun 'rgbddog predict'")
    n = int(frames.max()) + 1
    out_uv, out_s = np.full((n, len(JOINT_NAMES), 2), np.nan), np.full((n, len(JOINT_NAMES)), np.nan)
    out_uv[frames], out_s[frames] = uv, score
    return np.arange(n), out_uv, out_s


def dlc_csv_text(frames, uv, score, scorer: str = "rgbddog") -> str:
    """DeepLabCut 2D CSV text (three header rows, index first). frames (F,), uv (F, 43, 2) px, score (F, 43)."""
    index, uv, score = dense_rows(frames, uv, score)
    cols = [(j, c) for j in JOINT_NAMES for c in ("x", "y", "likelihood")]
    rows = ["scorer," + ",".join(scorer for _ in cols), "bodyparts," + ",".join(j for j, _ in cols),
            "coords," + ",".join(c for _, c in cols)]
    vals = np.concatenate([uv, score[..., None]], -1).reshape(len(index), -1)
    rows += [f"{i}," + ",".join(_fmt(v) for v in r) for i, r in zip(index, vals)]
    return "\n".join(rows) + "\n"


def dlc_dataframe(frames, uv, score, scorer: str = "rgbddog"):
    """The DeepLabCut pandas DataFrame: columns MultiIndex (scorer, bodyparts, coords), index 0..last frame."""
    try:
        import pandas as pd
    except ImportError:
        raise InputError(f"DeepLabCut .h5 needs pandas and PyTables; {_EXTRA_HELP}") from None
    index, uv, score = dense_rows(frames, uv, score)
    cols = pd.MultiIndex.from_product([[scorer], list(JOINT_NAMES), ["x", "y", "likelihood"]],
                                      names=["scorer", "bodyparts", "coords"])
    return pd.DataFrame(np.concatenate([uv, score[..., None]], -1).reshape(len(index), -1), index=index,
                        columns=cols)


def write_dlc_h5(path: Path, frames, uv, score, scorer: str = "rgbddog") -> Path:
    """DeepLabCut .h5 (key 'df_with_missing', table format), written whole or not at all."""
    df = dlc_dataframe(frames, uv, score, scorer)
    try:
        import tables  # noqa: F401  (pandas' HDF5 backend)
    except ImportError:
        raise InputError(f"DeepLabCut .h5 needs PyTables; {_EXTRA_HELP}") from None
    with tempfile.TemporaryDirectory() as d:          # PyTables writes to a path: build it aside, then move
        tmp = Path(d) / "tracks.h5"
        df.to_hdf(tmp, key="df_with_missing", format="table", mode="w")
        data = tmp.read_bytes()
    return atomic_write(path, lambda f: f.write(data))


def export_tracks(pred_dir, fmt: str, out, units: str = "mm") -> Path:
    """Write PRED's joints as `fmt` ('anipose': 3D from joints3d.csv, .csv; 'dlc': 2D from joints2d.csv,
    .csv or .h5) to `out`; returns the path. Bad input raises InputError before anything is written."""
    pred_dir, out = Path(pred_dir), Path(out)
    if fmt not in FORMATS:
        raise InputError(f"format '{fmt}' unknown; use one of {', '.join(FORMATS)}")
    need = "joints3d.csv" if fmt == "anipose" else "joints2d.csv"
    if not (pred_dir / need).is_file():
        raise InputError(f"'{pred_dir}' has no {need}; give a folder written by 'rgbddog predict --out'")
    suffixes = (".csv",) if fmt == "anipose" else (".csv", ".h5")
    if out.suffix.lower() not in suffixes:
        raise InputError(f"--out '{out}' must end in {' or '.join(suffixes)} for --format {fmt}")
    if fmt == "anipose":
        t = read_table(pred_dir / need, ["frame"], ("x", "y", "z", "score"))
        joints = np.stack([t["x"], t["y"], t["z"]], -1)
        text = anipose_csv_text(t["frame"].astype(int), joints, t["score"], t.get("fit_loss"), t.get("flagged"),
                                units)
        return atomic_write_text(out, text)
    frames, uv, score, _ = read_joints2d(pred_dir / need)
    if out.suffix.lower() == ".h5":
        return write_dlc_h5(out, frames, uv, score)
    return atomic_write_text(out, dlc_csv_text(frames, uv, score))
