"""Generated dog actions: plausible, not simulated.

Each action is planned as targets for a few joints (root, spine, head, tail,
toes), frame by frame, and solved by the same IK as retargeting (joint limits,
floor, the dog's own bones). Feet follow a footfall plan: during stance a toe
stays on one spot of the ground, during swing it travels in an arc to the next
foothold. Speeds and strides scale with the dog's leg length (Froude number),
so a chihuahua and a great dane walk alike.

Each action is one function `_name(plan) -> (_Targets, props)` plus one row
of `_TABLE` with its facts (gait, whether it moves, usual speed, tail wag).
The function usually builds the common body (`_body_path`: the trunk's path
and the footholds; `_targets`: IK targets that follow it), edits it (a leap,
a posture, a head overlay) and names its props; `generate` then wags the tail
and solves the IK. To add an action: write its function, add its row.
`ACTIONS` (the names, in table order) follows the table.

Units: metres, seconds, radians; world frame y up, the dog starts at the
origin facing +z (x = its left).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

from ..body.dog import Dog
from ..body.motion import Motion
from ..body.rotations import matrix_to_rotvec, rotvec_to_matrix
from ..body.skeleton import JOINT_INDEX as J, NUM_JOINTS
from ..errors import InputError
from .ik import solve_ik_windows
from .mocap import smooth_positions

FEET = ("lFinger", "rFinger", "lToe", "rToe")          # toe tips: left fore, right fore, left hind, right hind
GRAVITY = 9.81


@dataclass(frozen=True)
class Box:
    """An axis-aligned prop in the world (a pole, a table): centre and size, metres."""
    centre: tuple[float, float, float]
    size: tuple[float, float, float]


@dataclass(frozen=True)
class ActionSpec:
    """What to generate. speed None: the action's usual speed for this dog's size."""
    action: str
    seconds: float = 4.0
    speed: float | None = None          # m/s along the path
    turn_deg_per_s: float = 0.0         # heading change (turn: on the spot)
    seed: int = 0
    fps: float = 60.0

    def validate(self) -> "ActionSpec":
        if self.action not in ACTIONS:
            raise InputError(f"unknown action '{self.action}'; choose one of: {', '.join(ACTIONS)}")
        if not 0.5 <= self.seconds <= 120:
            raise InputError(f"--seconds {self.seconds} must be between 0.5 and 120")
        if self.speed is not None and not 0.0 <= self.speed <= 10.0:
            raise InputError(f"--speed {self.speed} must be between 0 and 10 m/s")
        if abs(self.turn_deg_per_s) > 360:
            raise InputError("--turn must be within +-360 degrees per second")
        return self


# footfall phases (fraction of a stride at which each foot lands) and duty factors
_GAITS = {
    "walk": dict(phase=(0.25, 0.75, 0.0, 0.5), duty=0.65, froude=0.2, stride=1.6, lift=0.10, bob=0.01),
    "trot": dict(phase=(0.0, 0.5, 0.5, 0.0), duty=0.45, froude=0.7, stride=2.3, lift=0.14, bob=0.02),
}


def _yaw(psi):
    """(F,) headings -> (F, 3, 3) rotations about y (psi = 0 faces +z)."""
    c, s = np.cos(psi), np.sin(psi)
    R = np.zeros(psi.shape + (3, 3))
    R[..., 0, 0], R[..., 0, 2], R[..., 1, 1], R[..., 2, 0], R[..., 2, 2] = c, s, 1.0, -s, c
    return R


def _pitch(theta):
    """(F,) pitch angles -> (F, 3, 3) rotations about x (positive: nose down)."""
    c, s = np.cos(theta), np.sin(theta)
    P = np.zeros(theta.shape + (3, 3))
    P[..., 0, 0], P[..., 1, 1], P[..., 1, 2], P[..., 2, 1], P[..., 2, 2] = 1.0, c, -s, s, c
    return P


def _smoothstep(x):
    x = np.clip(x, 0.0, 1.0)
    return x * x * (3 - 2 * x)


class _Plan:
    """Body path, ground and footholds of one action; produces IK targets.

    speed (m/s) and turn (rad/s) come from the spec and the action's row; an
    action's function may set the props (obstacles, table) and pivot first."""

    def __init__(self, dog: Dog, spec: ActionSpec, action: _Action):
        self.dog, self.spec = dog, spec
        self.rng = np.random.default_rng(spec.seed)
        self.F = int(round(spec.seconds * spec.fps))
        self.t = np.arange(self.F) / spec.fps
        X = dog.neutral_joints
        self.X = X
        self.leg = float(X[[J["lLeg"], J["rLeg"]], 1].mean())          # hip height: the leg length
        self.home = X[[J[f] for f in FEET]] - [X[0, 0], 0.0, X[0, 2]]   # toes relative to the root's ground point
        self.obstacles = []                                             # (z_from, z_to, height) bands
        self.table = None                                               # (z_from, z_to, height)
        self.pivot = 0.0                                                # turning on the spot: pivot ahead of the hips (m)
        self.gait, self.moves = action.gait, action.moves
        usual = action.speed * np.sqrt(_GAITS[action.gait]["froude"] * GRAVITY * self.leg)   # Froude: v = sqrt(Fr g l)
        self.speed = (spec.speed if spec.speed is not None else usual) if action.moves else 0.0
        self.turn = np.radians(spec.turn_deg_per_s)

    # ---- path: constant speed and turn rate (an arc), analytic for any t
    def path(self, t, speed, turn):
        psi = turn * t
        if speed == 0.0 and self.pivot:
            p = np.stack([-self.pivot * np.sin(psi), np.zeros_like(t), self.pivot * (1 - np.cos(psi))], -1)
        elif abs(turn) < 1e-9:
            p = np.stack([np.zeros_like(t), np.zeros_like(t), speed * t], -1)
        else:
            r = speed / turn
            p = np.stack([r * (1 - np.cos(psi)), np.zeros_like(t), r * np.sin(psi)], -1)
        return p, psi

    def ground(self, x, z):
        h = np.zeros(np.broadcast(x, z).shape)
        if self.table is not None:
            z0, z1, height = self.table
            h = np.where((z > z0) & (z < z1), height, h)
        return h

    # ---- feet: stance on one spot, swing in an arc between footholds
    def feet(self, speed, turn, gait, lift_scale=1.0):
        g = _GAITS[gait]
        stride = g["stride"] * self.leg
        freq = speed / stride if speed > 1e-6 else (1.2 * np.sqrt(GRAVITY / self.leg) / (2 * np.pi) if turn else 0.0)
        toes = np.zeros((self.F, 4, 3))
        planted = np.ones((self.F, 4), dtype=bool)
        if freq == 0.0:          # standing: every foot stays where it stands
            toes[:] = self.home
            return toes, planted
        duty = g["duty"]
        for k in range(4):
            phase = (freq * self.t + 1.0 - g["phase"][k]) % 1.0          # 0 = touchdown
            cycle = np.floor(freq * self.t + 1.0 - g["phase"][k])
            stance = phase < duty
            # foothold of cycle c: the home point of the body at the middle of that stance
            def foothold(c):
                t_mid = (c - 1.0 + g["phase"][k] + 0.5 * duty) / freq
                p, psi = self.path(np.atleast_1d(t_mid), speed, turn)
                pos = p + (_yaw(psi) @ self.home[k][:, None])[..., 0]
                pos[..., 1] = self.ground(pos[..., 0], pos[..., 2]) + self.home[k, 1]
                return pos
            here = foothold(cycle)
            nxt = foothold(cycle + 1)
            s = _smoothstep((phase - duty) / (1.0 - duty))                # swing progress 0..1
            pos = np.where(stance[:, None], here, here + (nxt - here) * s[:, None])
            arc = np.sin(np.pi * np.clip((phase - duty) / (1.0 - duty), 0, 1))
            lift = g["lift"] * self.leg * lift_scale
            clear = np.zeros(self.F)
            for z0, z1, h in self.obstacles:                              # step higher over a pole
                crosses = ((here[:, 2] < z1) & (nxt[:, 2] > z0))
                clear = np.maximum(clear, np.where(crosses, h + 0.5 * lift, 0.0))
            pos[:, 1] += np.where(stance, 0.0, arc * (lift + clear))
            toes[:, k] = pos
            planted[:, k] = stance
        return toes, planted

    # ---- targets for the IK
    def targets(self, root_ground, psi, toes, bob=0.0, pitch=0.0, lift_front=0.0, lift_hind=0.0):
        """Targets (F, 43, 3) and weights (F, 43): trunk, head and tail follow the body frame."""
        X, F = self.X, self.F
        R = _yaw(psi)
        if np.any(pitch):
            R = R @ _pitch(pitch)
        rel = X - [X[0, 0], 0.0, X[0, 2]]
        body = root_ground[:, None, :] + np.einsum("fij,kj->fki", R, rel)
        body[:, :, 1] += bob[:, None] if np.ndim(bob) else bob
        # the fore part rides on the front feet's ground, the hind part on the hind feet's
        tgt = body.copy()
        for name in ("spine02", "neck01", "neck02", "neck03", "neck04", "head", "nose", "lShoulder", "rShoulder"):
            tgt[:, J[name], 1] += lift_front
        for name in ("root", "tailBase", "lLeg", "rLeg"):
            tgt[:, J[name], 1] += lift_hind
        tgt[:, J["spine01"], 1] += 0.5 * (lift_front + lift_hind)
        tgt[:, [J[f] for f in FEET]] = toes
        w = np.zeros((F, NUM_JOINTS))
        for name, wt in (("root", 3.0), ("spine01", 1.0), ("spine02", 2.0), ("lLeg", 1.0), ("rLeg", 1.0),
                         ("lShoulder", 0.5), ("rShoulder", 0.5), ("head", 0.5), ("nose", 0.3),
                         ("tailBase", 0.3), ("tail3", 0.1), ("tailEnd", 0.1)):
            w[:, J[name]] = wt
        w[:, [J[f] for f in FEET]] = 4.0
        return tgt, w


@dataclass
class _BodyPath:
    """Where the trunk and the toes go, frame by frame; an action may edit it before `_targets`."""
    root_ground: np.ndarray     # (F, 3) the root's point on the ground, m
    psi: np.ndarray             # (F,) heading, rad
    toes: np.ndarray            # (F, 4, 3) toe tips (FEET order), m
    bob: np.ndarray             # (F,) trunk height offset, m
    pitch: np.ndarray           # (F,) trunk pitch, rad (positive: nose down)
    lift_front: np.ndarray      # (F,) fore trunk raised by the ground under the front feet, m
    lift_hind: np.ndarray       # (F,) hind trunk raised likewise, m


@dataclass
class _Targets:
    """What the IK solves for; an action may edit it (postures, overlays)."""
    tgt: np.ndarray             # (F, 43, 3) joint targets, m
    w: np.ndarray               # (F, 43) their weights (0: free)
    psi: np.ndarray             # (F,) heading, rad: the root's initial rotation
    pitch: np.ndarray           # (F,) trunk pitch, rad: likewise


def _body_path(plan: _Plan) -> _BodyPath:
    """The trunk along the plan's path at its speed and turn, the feet in its gait; bob only when moving."""
    F, t, leg, speed = plan.F, plan.t, plan.leg, plan.speed
    root_ground, psi = plan.path(t, speed, plan.turn)
    toes, _ = plan.feet(speed, plan.turn, plan.gait)
    g = _GAITS[plan.gait]
    freq = speed / (g["stride"] * leg) if speed > 0 else 0.0
    bob = g["bob"] * leg * np.cos(4 * np.pi * freq * t) if plan.moves else np.zeros(F)
    return _BodyPath(root_ground, psi, toes, bob, np.zeros(F), np.zeros(F), np.zeros(F))


def _targets(plan: _Plan, path: _BodyPath) -> _Targets:
    """IK targets and weights for the whole body following `path` (see _Plan.targets)."""
    tgt, w = plan.targets(path.root_ground, path.psi, path.toes, path.bob, path.pitch, path.lift_front, path.lift_hind)
    return _Targets(tgt, w, path.psi, path.pitch)


def _rotate_about(points, pivot, axis, angle):
    """Rotate (F, K, 3) points about an axis through pivot (F, 3) by angle (F,) (Rodrigues)."""
    R = rotvec_to_matrix(axis * angle[:, None])
    return pivot[:, None] + np.einsum("fij,fkj->fki", R, points - pivot[:, None])


def _wiggle(rng, t, freqs=(0.15, 0.23, 0.37)):
    """A smooth random signal in [-1, 1] (sum of slow sines with random phases)."""
    sig = sum(np.sin(2 * np.pi * f * t + rng.uniform(0, 2 * np.pi)) for f in freqs)
    return sig / len(freqs)


def _blend_in(t):
    """(F,) times -> (F, 1, 1) weight of a posture: standing until 0.3 s, in the pose from 1.5 s."""
    return _smoothstep((t - 0.3) / 1.2)[:, None, None]


# ---- overlays shared by several actions (they edit _Targets in place)

def _turn_head(plan: _Plan, body: _Targets) -> None:
    """The head looks about: a slow random yaw (+-45 deg) and pitch (+-20 deg) about the neck's base."""
    F, t, psi, tgt, w = plan.F, plan.t, body.psi, body.tgt, body.w
    head_names = [J[n] for n in ("neck02", "neck03", "neck04", "head", "nose")]
    neck_base = tgt[:, J["neck01"]]
    yaw = np.radians(45.0) * _wiggle(plan.rng, t)
    pitch_h = np.radians(20.0) * _wiggle(plan.rng, t, (0.11, 0.29))
    up = np.array([0.0, 1.0, 0.0])
    tgt[:, head_names] = _rotate_about(tgt[:, head_names], neck_base, up, yaw)
    side = np.stack([np.cos(psi + yaw), np.zeros(F), -np.sin(psi + yaw)], -1)
    for f in range(F):
        tgt[f, head_names] = _rotate_about(tgt[f:f + 1, head_names], neck_base[f:f + 1], side[f], pitch_h[f:f + 1])[0]
    w[:, J["head"]] = 1.0
    w[:, J["nose"]] = 1.0


def _wag_tail(plan: _Plan, body: _Targets, amp_deg: float, hz: float) -> None:
    """Swing the tail side to side about its base: amp_deg at the tip (less towards the base), hz wags/s."""
    t, tgt, w = plan.t, body.tgt, body.w
    tail = [J[n] for n in ("tail1", "tail2", "tail3", "tail4", "tail5", "tail6", "tailEnd")]
    wag = np.radians(amp_deg) * np.sin(2 * np.pi * hz * t)
    for k, j in enumerate(tail):
        tgt[:, j] = _rotate_about(tgt[:, j:j + 1], tgt[:, J["tailBase"]], np.array([0.0, 1.0, 0.0]),
                                  wag * (k + 1) / len(tail))[:, 0]
        w[:, j] = 0.4


# ---- the actions: plan -> (IK targets, props). Each one's facts are its row in _TABLE.

def _plain(plan: _Plan):
    """walk, trot, tail_wag: nothing of their own; their row's gait, speed and tail wag say it all."""
    return _targets(plan, _body_path(plan)), ()


def _jump(plan: _Plan):
    """Trot, with one leap in the middle: all feet leave the ground, the trunk flies a parabola."""
    path = _body_path(plan)
    t, leg = plan.t, plan.leg
    t_jump, flight = 0.5 * plan.spec.seconds, 2 * np.sqrt(2 * 0.5 * leg / GRAVITY)   # a leap half a leg high
    s = (t - t_jump) / flight
    air = (s > 0) & (s < 1)
    height = np.where(air, 4 * 0.5 * leg * s * (1 - s), 0.0)
    path.bob = path.bob + height
    tuck = 0.4 * leg * np.sin(np.pi * np.clip(s, 0, 1))
    toes = path.toes                                                  # in the air, the feet fly along, tucked
    toes[air, :, 1] = np.maximum(toes[air, :, 1],
                                 height[air, None] + plan.home[:, 1] + 0.35 * leg - tuck[air, None] * 0.3)
    path.pitch = -0.25 * np.sin(2 * np.pi * np.clip(s, 0, 1))
    return _targets(plan, path), ()


def _paws_apart(plan: _Plan) -> float:
    """Width of a prop across the path (m): three times the front paws' spacing, plus 0.3."""
    X = plan.X
    return 3.0 * abs(X[J["lFinger"], 0] - X[J["rFinger"], 0]) + 0.3


def _poles(plan: _Plan):
    """Walk over four low poles (a fifth of the leg high), about one body length apart."""
    dog, leg, speed, seconds = plan.dog, plan.leg, plan.speed, plan.spec.seconds
    gap = 0.9 * dog.params.body_length_ratio * dog.params.withers_height if dog.params else 1.0 * leg
    h = 0.2 * leg
    plan.obstacles = [(z - 0.02, z + 0.02, h) for z in 0.6 * speed * seconds * 0.3 + gap * np.arange(4)]
    width = _paws_apart(plan)
    props = tuple(Box((0.0, h / 2, 0.5 * (z0 + z1)), (width, h, z1 - z0)) for z0, z1, h in plan.obstacles)
    return _targets(plan, _body_path(plan)), props


def _table(plan: _Plan):
    """Walk onto a low table (at most 0.3 m) and off it; the trunk rides up on the feet that are on it."""
    leg, speed, seconds = plan.leg, plan.speed, plan.spec.seconds
    height = min(0.30, 0.8 * leg)
    z0 = 0.3 * speed * seconds
    plan.table = (z0, z0 + 0.4 * speed * seconds, height)
    width = _paws_apart(plan)
    props = (Box((0.0, height / 2, z0 + 0.2 * speed * seconds), (width, height, 0.4 * speed * seconds)),)
    path = _body_path(plan)
    toes, home = path.toes, plan.home
    fore = 0.5 * (toes[:, 0, 1] + toes[:, 1, 1]) - home[:2, 1].mean()
    hind = 0.5 * (toes[:, 2, 1] + toes[:, 3, 1]) - home[2:, 1].mean()
    # smoothed, so the trunk climbs rather than jolts with each foot
    fps = plan.spec.fps
    path.lift_front, path.lift_hind = (smooth_positions(v[:, None, None], fps, 2.0)[:, 0, 0] for v in (fore, hind))
    return _targets(plan, path), props


def _sit(plan: _Plan):
    """Sit and look about: the withers stay, the back tilts up 40 degrees about them, the hind feet come
    forward under the hips."""
    body = _targets(plan, _body_path(plan))
    X, F, leg, psi, tgt, w = plan.X, plan.F, plan.leg, body.psi, body.tgt, body.w
    blend = _blend_in(plan.t)
    pose = tgt.copy()
    d = np.linalg.norm(X[J["spine02"]] - X[0])
    s2 = tgt[:, J["spine02"]]
    back = np.stack([np.sin(psi), np.zeros(F), np.cos(psi)], -1)            # heading direction
    root = s2 - d * (np.cos(np.radians(40.0)) * back + [0.0, np.sin(np.radians(40.0)), 0.0])
    pose[:, J["root"]] = root
    pose[:, J["spine01"]] = 0.5 * (root + s2) + [0.0, 0.02 * leg, 0.0]
    half_hip = 0.5 * abs(X[J["lLeg"], 0] - X[J["rLeg"], 0])
    left = np.stack([np.cos(psi), np.zeros(F), -np.sin(psi)], -1)
    for s, k, sign in (("l", 2, 1.0), ("r", 3, -1.0)):
        toe = root + sign * (half_hip + 0.05 * leg) * left + 0.3 * leg * back
        toe[:, 1] = plan.home[k, 1]
        pose[:, J[f"{s}Toe"]] = toe
        pose[:, J[f"{s}Ankle"]] = toe - 0.55 * leg * back + [0.0, 0.05 * leg, 0.0]
    pose[:, J["tailBase"]] = root - 0.1 * leg * back + [0.0, -0.15 * leg, 0.0]
    for j in ("lAnkle", "rAnkle"):
        w[:, J[j]] = np.maximum(w[:, J[j]], 2.0 * blend[:, 0, 0])
    for j in ("lLeg", "rLeg", "spine01"):      # the standing hips would hold the rear up
        w[:, J[j]] *= 1.0 - blend[:, 0, 0]
    body.pitch = -np.radians(40.0) * blend[:, 0, 0]
    body.tgt = tgt + blend * (pose - tgt)
    _turn_head(plan, body)
    return body, ()


def _lie_down(plan: _Plan):
    """Lie down like a sphinx and look about: elbows and hocks on the floor, front paws forward."""
    body = _targets(plan, _body_path(plan))
    X, leg, tgt, w = plan.X, plan.leg, body.tgt, body.w
    blend = _blend_in(plan.t)
    pose = tgt.copy()
    drop = X[J["spine02"], 1] - 0.35 * leg
    for name in ("root", "spine01", "spine02", "lShoulder", "rShoulder", "lLeg", "rLeg", "neck01", "neck02",
                 "neck03", "neck04", "head", "nose", "tailBase"):
        pose[:, J[name], 1] -= drop * (0.9 if name in ("head", "nose", "neck04", "neck03") else 1.0)
    for s in ("l", "r"):
        elbow = tgt[:, J[f"{s}Forearm"]].copy()
        elbow[:, 1] = 0.06 * leg
        pose[:, J[f"{s}Forearm"]] = elbow
        reach = np.linalg.norm(X[J[f"{s}Finger"]] - X[J[f"{s}Forearm"]])
        pose[:, J[f"{s}Finger"]] = elbow + [0.0, -0.05 * leg, 0.9 * reach]
        pose[:, J[f"{s}Finger"], 1] = 0.01
        w[:, J[f"{s}Forearm"]] = 2.0 * blend[:, 0, 0]
    for s in ("l", "r"):
        side = 1.0 if s == "l" else -1.0
        hock = pose[:, J["root"]] + [side * 0.35 * leg, 0.0, -0.25 * leg]
        hock[:, 1] = 0.05 * leg
        pose[:, J[f"{s}Ankle"]] = hock
        reach = np.linalg.norm(X[J[f"{s}Toe"]] - X[J[f"{s}Ankle"]])
        pose[:, J[f"{s}Toe"]] = hock + [side * 0.05 * leg, 0.0, 0.9 * reach]
        pose[:, J[f"{s}Toe"], 1] = 0.01
        w[:, J[f"{s}Ankle"]] = 2.0 * blend[:, 0, 0]
    body.tgt = tgt + blend * (pose - tgt)
    _turn_head(plan, body)
    return body, ()


def _look_around(plan: _Plan):
    """Stand and look about."""
    body = _targets(plan, _body_path(plan))
    _turn_head(plan, body)
    return body, ()


def _turn(plan: _Plan):
    """Turn on the spot (45 deg/s unless the spec asks for another rate), stepping round, looking about."""
    X = plan.X
    # turning on the spot pivots about the middle of the back, not about the hips
    plan.pivot = 0.5 * float(X[J["spine02"], 2] - X[0, 2])
    plan.turn = plan.turn or np.radians(45.0)
    body = _targets(plan, _body_path(plan))
    _turn_head(plan, body)
    return body, ()


def _shake(plan: _Plan):
    """Shake off water: a wave of roll from the head to the tail, 5 Hz, in the middle of the clip."""
    body = _targets(plan, _body_path(plan))
    F, t, leg, psi, tgt, w = plan.F, plan.t, plan.leg, body.psi, body.tgt, body.w
    env = np.sin(np.pi * np.clip((t - 0.5) / max(plan.spec.seconds - 1.0, 0.5), 0, 1)) ** 2
    for j, lag in ((J["nose"], 0.0), (J["head"], 0.0), (J["neck03"], 0.05), (J["neck01"], 0.1),
                   (J["spine02"], 0.15), (J["spine01"], 0.2), (J["root"], 0.25)):
        roll = np.radians(30.0) * env * np.sin(2 * np.pi * 5.0 * (t - lag))
        fwd = np.stack([np.sin(psi), np.zeros(F), np.cos(psi)], -1)
        axis_point = tgt[:, J["root"]].copy()
        for f in range(F):
            tgt[f, j] = _rotate_about(tgt[f:f + 1, j:j + 1], axis_point[f:f + 1] + [0, 0.1 * leg, 0], fwd[f],
                                      roll[f:f + 1])[0, 0]
        w[:, j] = max(w[0, j], 1.0)
    for j in (J["lEarOuter"], J["rEarOuter"]):     # the ears flap freely
        w[:, j] = 0.0
    return body, ()


@dataclass(frozen=True)
class _Action:
    """One row of the action table: the action's function and its facts."""
    make: Callable[[_Plan], tuple[_Targets, tuple[Box, ...]]]   # plan -> (IK targets, props)
    gait: str = "walk"          # footfall pattern in _GAITS (also sets the usual speed)
    moves: bool = False         # travels along its path; else speed 0 (feet step only to turn)
    speed: float = 1.0          # usual speed, times the gait's Froude speed (when moving and the spec gives none)
    wag_deg: float = 10.0       # tail wag amplitude at the tip, degrees
    wag_hz: float = 1.5         # tail wags per second


# The one table of actions, in the order ACTIONS lists them (seeds in scripts follow that order).
_TABLE: dict[str, _Action] = {
    "walk": _Action(_plain, moves=True),
    "trot": _Action(_plain, gait="trot", moves=True),
    "jump": _Action(_jump, gait="trot", moves=True),
    "poles": _Action(_poles, moves=True, speed=0.8),
    "table": _Action(_table, moves=True),
    "sit": _Action(_sit),
    "lie_down": _Action(_lie_down),
    "look_around": _Action(_look_around),
    "turn": _Action(_turn),
    "shake": _Action(_shake),
    "tail_wag": _Action(_plain, wag_deg=35.0, wag_hz=3.0),
}
ACTIONS = tuple(_TABLE)


def _solve(dog: Dog, body: _Targets, fps: float) -> Motion:
    """IK for the targets; the root's rotation starts at the heading and pitch."""
    init_rot = matrix_to_rotvec(_yaw(body.psi) @ _pitch(body.pitch))
    result = solve_ik_windows(dog.offsets, dog.neutral_quats, body.tgt, body.w, init_root_rotvec=init_rot,
                              init_root_pos=body.tgt[:, 0], floor=True)
    return Motion(dog.offsets, result.quats, result.root_pos, result.translations, 1.0 / fps)


def generate(dog: Dog, spec: ActionSpec) -> tuple[Motion, tuple[Box, ...]]:
    """Motion of `dog` doing `spec.action` (see ACTIONS), and the props it uses (poles, a table)."""
    spec = spec.validate()
    action = _TABLE[spec.action]
    plan = _Plan(dog, spec, action)
    body, props = action.make(plan)
    _wag_tail(plan, body, action.wag_deg, action.wag_hz)      # every action wags a little
    return _solve(dog, body, spec.fps), props
