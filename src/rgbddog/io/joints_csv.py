"""CSV files of joints per frame, in the dataset's joint order and names.

- joints3d.csv: frame, <joint>_x, <joint>_y, <joint>_z, <joint>_score   (camera frame, metres, 6 decimals)
- joints2d.csv: frame, mask_area, <joint>_u, <joint>_v, <joint>_score    (full-image pixels)
- gt.csv (written by `rgbddog render`): frame, in_view, <joint>_x, _y, _z, _u, _v
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from ..body.skeleton import JOINT_NAMES, NUM_JOINTS
from ..errors import InputError
from ..files import atomic_write_lines
from ..framestore import block_rows


GT_PREFIX, GT_FIELDS = ["frame", "in_view"], ("x", "y", "z", "u", "v")


def header(prefix: list[str], fields: tuple[str, ...]) -> list[str]:
    return prefix + [f"{n}_{f}" for n in JOINT_NAMES for f in fields]


def write_joints3d(path: Path, frames, joints_cam, score, extra: dict[str, np.ndarray] | None = None) -> None:
    """extra: per-frame columns appended after the joints (e.g. fit_loss, flagged). Written row by row
    (read a block at a time: stored, memory-mapped arrays stay unresident)."""
    extra = extra or {}

    def lines():
        yield ",".join(header(["frame"], ("x", "y", "z", "score")) + list(extra)) + "\n"
        for _, (frame, joints, scores, *cols) in block_rows(frames, joints_cam, score, *extra.values()):
            for k, (f, j, s) in enumerate(zip(frame, joints, scores)):
                vals = np.concatenate([j, s[:, None]], 1).reshape(-1)
                yield (f"{int(f)}," + ",".join(f"{v:.6f}" for v in vals)
                       + "".join(f",{c[k]:.6g}" for c in cols) + "\n")
    atomic_write_lines(path, lines())


def write_joints2d(path: Path, frames, uv, score, mask_area) -> None:
    def lines():
        yield ",".join(header(["frame", "mask_area"], ("u", "v", "score"))) + "\n"
        for _, block in block_rows(frames, uv, score, mask_area):
            for f, p, s, a in zip(*block):
                vals = np.concatenate([p, s[:, None]], 1).reshape(-1)
                yield f"{int(f)},{int(a)}," + ",".join(f"{v:.3f}" for v in vals) + "\n"
    atomic_write_lines(path, lines())


def write_gt(path: Path, frames, in_view, joints_cam, uv) -> None:
    """gt.csv: frames (F,), in_view (F,) bool (every joint inside the image), joints (F, 43, 3) camera
    frame metres, pixels (F, 43, 2)."""
    def lines():
        yield ",".join(header(GT_PREFIX, GT_FIELDS)) + "\n"
        for f, ok, j, p in zip(frames, in_view, joints_cam, uv):
            vals = np.concatenate([j, p], -1).reshape(-1)
            yield f"{int(f)},{int(ok)}," + ",".join(f"{v:.6f}" for v in vals) + "\n"
    atomic_write_lines(path, lines())


def read_table(path: Path, prefix: list[str], fields: tuple[str, ...]) -> dict[str, np.ndarray]:
    """A joints CSV -> {'frame': (F,), <prefix col>: (F,), <field>: (F, 43), <extra col>: (F,)} after checking
    the header (columns after the joints, e.g. fit_loss, are returned by name)."""
    path = Path(path)
    if not path.is_file():
        raise InputError(f"'{path}' not found")
    try:
        lines = path.read_text().splitlines()
    except UnicodeDecodeError:
        raise InputError(f"'{path}' is not a text file, so not a CSV rgbddog wrote; give the file from "
                         "'rgbddog predict' or 'rgbddog render'") from None
    want = header(prefix, fields)
    cols = lines[0].split(",") if lines else []
    if cols[:len(want)] != want:
        raise InputError(f"'{path}' does not have the expected header ({','.join(want[:4])},...)")
    try:
        data = np.array([[float(v) for v in ln.split(",")] for ln in lines[1:] if ln.strip()], ndmin=2)
    except ValueError:
        raise InputError(f"'{path}' has a non-numeric value") from None
    if data.size == 0:
        raise InputError(f"'{path}' has no rows")
    if data.shape[1] != len(cols):
        raise InputError(f"'{path}': rows have {data.shape[1]} values, the header {len(cols)}")
    out = {c: data[:, i] for i, c in enumerate(prefix)} | {c: data[:, len(want) + i] for i, c in enumerate(cols[len(want):])}
    per = data[:, len(prefix):len(want)].reshape(len(data), NUM_JOINTS, len(fields))
    for k, f in enumerate(fields):
        out[f] = per[:, :, k]
    return out


def read_joints3d(path: Path):
    t = read_table(path, ["frame"], ("x", "y", "z", "score"))
    return t["frame"].astype(int), np.stack([t["x"], t["y"], t["z"]], -1), t["score"]


def read_joints2d(path: Path):
    t = read_table(path, ["frame", "mask_area"], ("u", "v", "score"))
    return t["frame"].astype(int), np.stack([t["u"], t["v"]], -1), t["score"], t["mask_area"]


def read_gt(path: Path):
    """gt.csv -> (frames (F,), in_view (F,) bool, joints_cam (F, 43, 3), uv (F, 43, 2))."""
    t = read_table(path, GT_PREFIX, GT_FIELDS)
    return (t["frame"].astype(int), t["in_view"] > 0, np.stack([t["x"], t["y"], t["z"]], -1),
            np.stack([t["u"], t["v"]], -1))
