"""Footfalls and stride figures from 3D joints (any camera frame; the floor is fitted from the paws).

Per paw (toe tips lFinger, rFinger, lToe, rToe): stance = the paw's speed is below a threshold and it
is near the floor, swing otherwise; runs shorter than `min_run_s` are merged into their neighbours.
See docs/gait.md for every definition."""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.ndimage import gaussian_filter1d

from ..body.skeleton import JOINT_INDEX as J
from ..errors import InputError
from .floor import Floor, fit_floor

#: (label, joint): left fore, right fore, left hind, right hind.
PAWS = (("LF", "lFinger"), ("RF", "rFinger"), ("LH", "lToe"), ("RH", "rToe"))
GAITS = ("walk", "trot", "pace", "canter", "gallop")


@dataclass
class Gait:
    fps: float
    floor: Floor
    stance: np.ndarray              # (F, 4) bool, PAWS order
    height: np.ndarray              # (F, 4) paw height above its own stance level, m
    speed: np.ndarray               # (F, 4) paw speed, m/s (smoothed)
    touchdowns: list                # per paw: frame indices (0-based into the sequence) where stance starts
    liftoffs: list                  # per paw: frames where swing starts
    duty: np.ndarray                # (4,) duty factor per paw (complete strides; nan when none)
    stride_length: float            # m: median distance between successive footholds of one paw
    stride_period: float            # s: median time between successive touchdowns of one paw
    speed_mps: float                # m/s: the trunk's displacement over one stride, per stride time
    phases: dict                    # 'LF', 'RF', 'RH' touchdown phase after LH's (0..1 of a stride)
    name: str                       # walk, trot, pace, canter or gallop
    thresholds: dict = field(default_factory=dict)

    @property
    def duty_factor(self) -> float:
        """Mean duty factor of the four paws."""
        return float(np.nanmean(self.duty))

    @property
    def cadence(self) -> float:
        """Strides per minute."""
        return 60.0 / self.stride_period


def _runs(b: np.ndarray):
    """bool (F,) -> [(value, start, stop)] runs."""
    edges = np.flatnonzero(np.diff(b.astype(np.int8))) + 1
    starts = np.r_[0, edges]
    stops = np.r_[edges, len(b)]
    return [(bool(b[s]), int(s), int(e)) for s, e in zip(starts, stops)]


def _clean(b: np.ndarray, min_run: int) -> np.ndarray:
    """Merge runs shorter than min_run (inner runs only) into their neighbours, shortest first."""
    b = b.copy()
    while True:
        runs = _runs(b)
        inner = [(e - s, s, e, v) for v, s, e in runs[1:-1] if e - s < min_run]
        if not inner:
            return b
        _, s, e, v = min(inner)
        b[s:e] = not v


def _circ_mean(x):
    a = 2 * np.pi * np.asarray(x)
    return float((np.angle(np.mean(np.exp(1j * a))) / (2 * np.pi)) % 1.0)


def _circ_dist(a, b):
    d = abs(a - b) % 1.0
    return min(d, 1.0 - d)


def name_gait(phases: dict, duty: float, sync: float = 0.1, tol: float = 0.125) -> str:
    """The gait from the touchdown phases (fraction of a stride after the left hind's: 'LF', 'RF', 'RH')
    and the mean duty factor. Symmetric (each pair's left and right half a stride apart, within tol):
    pace (fore lands with the hind of its side), trot (with the diagonal hind), else walk (four beats).
    Asymmetric: canter when a diagonal pair lands together (within sync: three beats), else gallop."""
    lf, rf, rh = phases["LF"], phases["RF"], phases["RH"]
    symmetric = _circ_dist(rh, 0.5) <= tol and _circ_dist(rf - lf, 0.5) <= tol
    if symmetric:
        if _circ_dist(lf, 0.0) <= tol:
            return "pace"
        if _circ_dist(lf, 0.5) <= tol:
            return "trot"
        return "walk"
    if _circ_dist(lf, rh) <= sync or _circ_dist(rf, 0.0) <= sync:    # LF with RH, or RF with LH
        return "canter"
    return "gallop"


def _fill(joints: np.ndarray) -> np.ndarray:
    """Linear interpolation over frames with NaN joints (flagged predictions)."""
    bad = ~np.isfinite(joints).all(axis=(1, 2))
    if bad.all():
        raise InputError("every frame of the prediction is NaN")
    if bad.any():
        idx = np.arange(len(joints))
        joints = joints.copy()
        flat = joints.reshape(len(joints), -1)
        for c in range(flat.shape[1]):
            flat[bad, c] = np.interp(idx[bad], idx[~bad], flat[~bad, c])
    return joints


def jitter(joints: np.ndarray) -> float:
    """Frame-to-frame noise of joint positions (m): the median absolute second difference / 0.6745 / sqrt(6)
    (white noise of std s gives second differences of std sqrt(6) s; smooth motion adds little)."""
    d2 = joints[2:] - 2 * joints[1:-1] + joints[:-2]
    return float(np.nanmedian(np.abs(d2)) / 0.6745 / np.sqrt(6))


def analyse_gait(joints: np.ndarray, fps: float, smooth_s: float | None = None, speed_factor: float = 0.3,
                 lift_factor: float = 0.12, min_run_s: float = 0.07) -> Gait:
    """(F, 43, 3) joints (metres, one frame per 1/fps s, any fixed camera) -> Gait.

    smooth_s: Gaussian smoothing of the positions before speeds (s, sigma); None: 0.02 s when the joints'
    jitter (see `jitter`) is below 3 mm, else 0.05 s (noisy predictions). A paw stands when its speed is
    below speed_factor x the trunk's speed (at least 0.05 m/s) and its height above its stance level is
    below lift_factor x the hip height (at least 2 cm)."""
    joints = np.asarray(joints, dtype=np.float64)
    if joints.ndim != 3 or joints.shape[1:] != (len(J), 3):
        raise InputError(f"joints must be (frames, {len(J)}, 3), got {joints.shape}")
    if not fps > 0:
        raise InputError(f"fps {fps} must be > 0")
    F = len(joints)
    if F < max(10, int(round(1.0 * fps))):
        raise InputError(f"{F} frames is too few for a gait: give at least 1 s ({int(round(fps))} frames)")
    joints = _fill(joints)
    noise = jitter(joints)
    if smooth_s is None:
        smooth_s = 0.02 if noise < 0.003 else 0.05
    sm = gaussian_filter1d(joints, smooth_s * fps, axis=0, mode="nearest") if smooth_s > 0 else joints
    vel = np.gradient(sm, axis=0) * fps
    paw_idx = [J[j] for _, j in PAWS]
    paws = sm[:, paw_idx]
    # a paw's speed at frame f: the slower of its moves from f-1 and to f+1, so that the last frame on a
    # foothold and the first one on the next count as standing (a central difference would blur both)
    step = np.linalg.norm(np.diff(paws, axis=0), axis=-1) * fps
    paw_speed = np.minimum(np.r_[step[:1], step], np.r_[step, step[-1:]])
    trunk = sm[:, [J["root"], J["spine01"], J["spine02"]]].mean(1)
    floor = fit_floor(paws, paw_speed, trunk)

    hips = sm[:, [J["lLeg"], J["rLeg"]]].mean(1)
    leg = float(np.median(floor.height(hips)))
    h = floor.height(paws)
    slow = paw_speed <= np.quantile(paw_speed, 0.3, axis=0)
    base = np.array([np.median(h[slow[:, k], k]) for k in range(4)])
    height = h - base
    tv = vel[:, J["root"]] - (vel[:, J["root"]] @ floor.up)[:, None] * floor.up
    trunk_speed = float(np.median(np.linalg.norm(tv, axis=-1)))
    v_thr = max(speed_factor * trunk_speed, 0.05)
    h_thr = max(lift_factor * leg, 0.02)
    min_run = max(1, int(round(min_run_s * fps)))
    stance = np.stack([_clean((paw_speed[:, k] < v_thr) & (height[:, k] < h_thr), min_run) for k in range(4)], 1)

    touchdowns, liftoffs, duty, strides, periods = [], [], [], [], []
    flat = floor.flatten(paws)
    for k in range(4):
        runs = _runs(stance[:, k])
        td = [s for i, (v, s, e) in enumerate(runs) if v and i > 0]
        lo = [s for i, (v, s, e) in enumerate(runs) if not v and i > 0]
        touchdowns.append(td)
        liftoffs.append(lo)
        cyc = [stance[a:b, k].mean() for a, b in zip(td[:-1], td[1:])]
        duty.append(float(np.mean(cyc)) if cyc else np.nan)
        holds = [np.median(flat[s:e, k], axis=0) for v, s, e in runs if v]
        strides += [float(np.linalg.norm(b - a)) for a, b in zip(holds[:-1], holds[1:])]
        periods += list(np.diff(td) / fps)
    if min(len(t) for t in touchdowns) < 2 or not strides:
        raise InputError("no stepping found: each paw needs two touchdowns (a walking or running dog, "
                         f"{F / fps:.1f} s given)")
    T = float(np.median(periods))
    n = max(1, int(round(T * fps)))
    c = floor.flatten(trunk)
    speed = float(np.median(np.linalg.norm(c[n:] - c[:-n], axis=-1))) * fps / n if n < F else np.nan

    ref = np.asarray(touchdowns[2], dtype=float)     # left hind
    phases = {}
    for label, k in (("LF", 0), ("RF", 1), ("RH", 3)):
        ph = []
        for t in touchdowns[k]:
            i = np.searchsorted(ref, t, side="right") - 1
            if 0 <= i < len(ref) - 1:
                ph.append((t - ref[i]) / (ref[i + 1] - ref[i]))
            elif i >= 0:
                ph.append((t - ref[i]) / (T * fps))
        phases[label] = _circ_mean(ph) if ph else np.nan
    if any(np.isnan(v) for v in phases.values()):
        raise InputError("no stepping found: the paws' touchdowns do not line up in strides")
    name = name_gait(phases, float(np.nanmean(duty)))
    return Gait(fps, floor, stance, height, paw_speed, touchdowns, liftoffs, np.array(duty), float(np.median(strides)),
                T, speed, phases, name, dict(speed_mps=v_thr, height_m=h_thr, hip_height_m=leg, min_run_frames=min_run,
                                         smooth_s=smooth_s, jitter_m=noise))
