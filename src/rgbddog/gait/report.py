"""A prediction folder -> gait.json, footfalls.csv, angles.csv, footfalls.png, angles.png (atomic writes)."""
from __future__ import annotations

import io
import json
from pathlib import Path

import numpy as np

from ..errors import InputError
from ..files import atomic_write, atomic_write_text
from ..io.bvh import BvhError, parse_bvh
from ..io.joints_csv import read_joints3d
from .angles import joint_angles
from .footfalls import PAWS, Gait, analyse_gait


def read_frame_time(bvh: Path) -> float | None:
    """The frame time of a BVH file (s, `io.bvh.parse_bvh`), or None when the file is missing or unreadable."""
    bvh = Path(bvh)
    if not bvh.is_file():
        return None
    try:
        v = parse_bvh(bvh.read_text(errors="replace"))[2]
    except BvhError:
        return None
    return v if v and v > 0 else None


def _png(write_fig, path: Path):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig = write_fig(plt)
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=100)
    plt.close(fig)
    atomic_write(path, lambda f: f.write(buf.getvalue()))


def _footfall_fig(g: Gait, t):
    def draw(plt):
        fig, ax = plt.subplots(figsize=(10, 2.6))
        for row, (label, _) in enumerate(PAWS):
            st = g.stance[:, row]
            edges = np.flatnonzero(np.diff(np.r_[0, st.astype(int), 0]))
            for s, e in zip(edges[::2], edges[1::2]):
                ax.broken_barh([(t[s], (e - s) / g.fps)], (row - 0.35, 0.7), color="k")
        ax.set_yticks(range(4), [p for p, _ in PAWS])
        ax.invert_yaxis()
        ax.set_xlabel("time (s)")
        ax.set_title(f"{g.name}: stride {g.stride_length:.3f} m, {g.cadence:.0f} strides/min, "
                     f"duty {np.nanmean(g.duty):.2f}, {g.speed_mps:.2f} m/s  (black: stance)")
        fig.tight_layout()
        return fig
    return draw


def _angles_fig(angles: dict, t):
    def draw(plt):
        names = sorted({k[2:] for k in angles}, key=list(dict.fromkeys(k[2:] for k in angles)).index)
        fig, axes = plt.subplots(2, 3, figsize=(12, 6), sharex=True)
        for ax, n in zip(axes.ravel(), names):
            ax.plot(t, angles[f"l_{n}"], label="left")
            ax.plot(t, angles[f"r_{n}"], label="right")
            ax.set_title(n)
            ax.set_ylabel("degrees")
        for ax in axes[-1]:
            ax.set_xlabel("time (s)")
        axes[0, 0].legend()
        fig.tight_layout()
        return fig
    return draw


def gait_report(pred_dir, out_dir, fps: float | None = None, **options) -> tuple[Gait, list[str]]:
    """Analyse PRED/joints3d.csv; the frame rate is skeleton.bvh's Frame Time when present, else `fps`
    (default 30). options go to `analyse_gait`. Returns the Gait and the names written into out_dir."""
    pred_dir, out_dir = Path(pred_dir), Path(out_dir)
    if not pred_dir.is_dir():
        raise InputError(f"prediction folder '{pred_dir}' not found")
    frames, joints, _ = read_joints3d(pred_dir / "joints3d.csv")
    ft = read_frame_time(pred_dir / "skeleton.bvh")
    rate = 1.0 / ft if ft else float(fps if fps is not None else 30.0)
    if np.any(np.diff(frames) <= 0):
        raise InputError(f"'{pred_dir / 'joints3d.csv'}': frame numbers must increase")
    # frames the prediction skipped become NaN rows, interpolated by analyse_gait
    full = np.full((frames[-1] - frames[0] + 1,) + joints.shape[1:], np.nan)
    full[frames - frames[0]] = joints
    g = analyse_gait(full, rate, **options)
    idx = np.arange(len(full))
    t = idx / rate
    fr = idx + frames[0]

    paws = {}
    for k, (label, joint) in enumerate(PAWS):
        runs = np.flatnonzero(np.diff(np.r_[0, g.stance[:, k].astype(int), 0]))
        paws[label] = dict(
            joint=joint, stance_frames=int(g.stance[:, k].sum()), swing_frames=int((~g.stance[:, k]).sum()),
            touchdowns=[int(fr[i]) for i in g.touchdowns[k]], liftoffs=[int(fr[i]) for i in g.liftoffs[k]],
            stance_spans=[[int(fr[s]), int(fr[e - 1])] for s, e in zip(runs[::2], runs[1::2])],
            duty_factor=None if np.isnan(g.duty[k]) else round(float(g.duty[k]), 4))
    summary = dict(
        gait=g.name, fps=rate, frames=len(full), interpolated_frames=int(len(full) - len(frames)),
        stride_length_m=round(g.stride_length, 4), stride_period_s=round(g.stride_period, 4),
        cadence_strides_per_min=round(g.cadence, 2), speed_mps=round(g.speed_mps, 4),
        duty_factor=round(float(np.nanmean(g.duty)), 4),
        phases_after_LH={k: round(v, 4) for k, v in g.phases.items()},
        paws=paws,
        floor=dict(point_cam_m=[round(float(v), 5) for v in g.floor.point],
                   up_cam=[round(float(v), 5) for v in g.floor.up], inliers=g.floor.inliers,
                   rms_m=round(g.floor.rms, 5)),
        thresholds={k: round(float(v), 4) for k, v in g.thresholds.items()})
    angles = joint_angles(_fill_nan(full))
    out_dir.mkdir(parents=True, exist_ok=True)
    atomic_write_text(out_dir / "gait.json", json.dumps(summary, indent=1) + "\n")
    head = ["frame", "time_s"] + [f"{p}_{c}" for p, _ in PAWS for c in ("stance", "height_m", "speed_mps")]
    rows = [",".join(head)]
    for i in idx:
        vals = "".join(f",{int(g.stance[i, k])},{g.height[i, k]:.5f},{g.speed[i, k]:.5f}" for k in range(4))
        rows.append(f"{fr[i]},{t[i]:.5f}{vals}")
    atomic_write_text(out_dir / "footfalls.csv", "\n".join(rows) + "\n")
    names = list(angles)
    rows = [",".join(["frame", "time_s"] + [f"{n}_deg" for n in names])]
    for i in idx:
        rows.append(f"{fr[i]},{t[i]:.5f}" + "".join(f",{angles[n][i]:.3f}" for n in names))
    atomic_write_text(out_dir / "angles.csv", "\n".join(rows) + "\n")
    _png(_footfall_fig(g, t), out_dir / "footfalls.png")
    _png(_angles_fig(angles, t), out_dir / "angles.png")
    return g, ["gait.json", "footfalls.csv", "angles.csv", "footfalls.png", "angles.png"]


def _fill_nan(joints):
    from .footfalls import _fill
    return _fill(joints)
