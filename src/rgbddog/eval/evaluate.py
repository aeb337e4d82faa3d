"""`rgbddog evaluate`: a folder written by `predict` against a recording's gt.csv, in the paper's table
layout (`eval.metrics`)."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from ..errors import InputError
from ..files import atomic_write_text
from ..io.joints_csv import read_gt, read_joints2d, read_joints3d
from .metrics import format_table, metrics_2d, metrics_3d


def evaluate_prediction(pred_dir, gt_path, name: str | None = None, method: str | None = None) -> tuple[str, dict]:
    """-> (the table as text, the metrics.json content) over the frames both files have. When the folder
    has joints3d_network.csv (a refined prediction), the network alone gets a row too."""
    pred_dir = Path(pred_dir)
    f3, j3, _ = read_joints3d(pred_dir / "joints3d.csv")
    f2, uv, _, area = read_joints2d(pred_dir / "joints2d.csv")
    fg, _, jg, uvg = read_gt(gt_path)
    common = np.intersect1d(f3, fg)
    if len(common) == 0:
        raise InputError(f"no frame of {pred_dir}/joints3d.csv is in {gt_path}: are they the same sequence?")
    i3, i2, ig = (np.searchsorted(f, common) for f in (f3, f2, fg))
    table = metrics_3d(j3[i3], jg[ig]) | metrics_2d(uv[i2], uvg[ig], area[i2])
    name = name or Path(gt_path).resolve().parent.name
    rows, result = [], {}
    net_path = pred_dir / "joints3d_network.csv"
    if net_path.is_file():
        fn, jn, _ = read_joints3d(net_path)
        result["network"] = metrics_3d(jn[np.searchsorted(fn, common)], jg[ig])
        rows.append((name, "network", result["network"]))
    method = method or ("refined" if rows else "network")
    rows.append((name, method, table))
    return format_table(rows), {"dog": name, "method": method, "frames": int(len(common)), "metrics": table} | result


def write_metrics(pred_dir, metrics: dict) -> Path:
    """PRED/metrics.json (atomic)."""
    return atomic_write_text(Path(pred_dir) / "metrics.json", json.dumps(metrics, indent=2) + "\n")
