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

Postures far from standing (lying on a side or the back, curled up, bowing,
stretching, rearing) are keyframes instead: a few `_Pose`s (targets in the
trunk's own frame, and where the trunk is: height, roll, pitch) that
`_keyframes` blends in time; lying ones are set down on the floor by their
flesh after the IK (`_settle`).

Units: metres, seconds, radians; world frame y up, the dog starts at the
origin facing +z (x = its left).
"""
from __future__ import annotations

import functools
from dataclasses import dataclass
from typing import Callable

import numpy as np

from ..body.dog import Dog
from ..body.motion import Motion
from ..body.rotations import matrix_to_rotvec, quat_to_matrix, rotvec_to_matrix
from ..body.skeleton import JOINT_INDEX as J, NUM_JOINTS, rotation_limits
from ..errors import InputError
from .ik import IKResult, IKWeights, dof_mask, solve_ik_windows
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
    # rotary gallop (Hildebrand 1977, the dog's fast gait): hind pair then fore pair, each 0.1 apart, the lead
    # changing side (LH, RH, RF, LF); Froude 2.5 and stride 3 legs from Alexander & Jayes' (1983) relative
    # stride 2.3 Fr^0.3; one bound a stride (`_gallop`), so bob is its own there
    "gallop": dict(phase=(0.55, 0.45, 0.0, 0.1), duty=0.3, froude=2.5, stride=3.0, lift=0.2, bob=0.0),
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


def _roll(phi):
    """(F,) roll angles -> (F, 3, 3) rotations about z, the trunk's long axis (positive: right side down)."""
    c, s = np.cos(phi), np.sin(phi)
    R = np.zeros(phi.shape + (3, 3))
    R[..., 0, 0], R[..., 0, 1], R[..., 1, 0], R[..., 1, 1], R[..., 2, 2] = c, -s, s, c, 1.0
    return R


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
        self.profile = None                                             # t -> (heading, speed and step rate factors):
                                                                        # a path that turns and slows as it likes
        self.gait, self.moves = action.gait, action.moves
        usual = action.speed * np.sqrt(_GAITS[action.gait]["froude"] * GRAVITY * self.leg)   # Froude: v = sqrt(Fr g l)
        self.speed = (spec.speed if spec.speed is not None else usual) if action.moves else 0.0
        self.turn = np.radians(spec.turn_deg_per_s)

    @functools.cached_property
    def flesh(self) -> "_Flesh":
        return _flesh(self.dog)

    # ---- path: constant speed and turn rate (an arc), analytic for any t
    def path(self, t, speed, turn):
        if self.profile is not None:
            return self._profiled_path(t, speed)
        psi = turn * t
        if speed == 0.0 and self.pivot:
            p = np.stack([-self.pivot * np.sin(psi), np.zeros_like(t), self.pivot * (1 - np.cos(psi))], -1)
        elif abs(turn) < 1e-9:
            p = np.stack([np.zeros_like(t), np.zeros_like(t), speed * t], -1)
        else:
            r = speed / turn
            p = np.stack([r * (1 - np.cos(psi)), np.zeros_like(t), r * np.sin(psi)], -1)
        return p, psi

    def _profiled_path(self, t, speed):
        """The path of `profile`: heading and speed at any time, integrated on a fine grid from the origin at t = 0
        (the feet ask for times before and after the clip). The point that follows it is `pivot` ahead of the
        hips (a dog turns about the middle of its back, not about its hips)."""
        T = self.spec.seconds
        grid = np.arange(-T - 2.0, 2 * T + 2.0, 1.0 / 240)
        psi, slow, _ = self.profile(grid)
        v = speed * slow[:, None] * np.stack([np.sin(psi), np.zeros_like(psi), np.cos(psi)], -1)
        p = np.concatenate([[[0.0, 0.0, 0.0]], np.cumsum(0.5 * (v[1:] + v[:-1]), 0) / 240])
        p -= [np.interp(0.0, grid, p[:, i]) for i in range(3)]
        t = np.asarray(t, dtype=float)
        psi, psi0 = self.profile(t)[0], self.profile(np.zeros(1))[0][0]
        hips = self.pivot * np.stack([np.sin(psi) - np.sin(psi0), 0 * psi, np.cos(psi) - np.cos(psi0)], -1)
        return np.stack([np.interp(t, grid, p[:, i]) for i in range(3)], -1) - hips, psi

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
        strides, when = (lambda t: freq * t), (lambda n: n / freq)       # strides done by time t, and its inverse
        if self.profile is not None:                                      # a step rate that changes: its integral
            grid = np.arange(-self.spec.seconds - 2.0, 2 * self.spec.seconds + 2.0, 1.0 / 240)
            rate = freq * self.profile(grid)[2]
            n = np.concatenate([[0.0], np.cumsum(0.5 * (rate[1:] + rate[:-1])) / 240])
            n -= np.interp(0.0, grid, n)
            strides, when = (lambda t: np.interp(t, grid, n)), (lambda v: np.interp(v, n, grid))
        for k in range(4):
            phase = (strides(self.t) + 1.0 - g["phase"][k]) % 1.0       # 0 = touchdown
            cycle = np.floor(strides(self.t) + 1.0 - g["phase"][k])
            stance = phase < duty
            # foothold of cycle c: the home point of the body at the middle of that stance
            def foothold(c):
                t_mid = when(c - 1.0 + g["phase"][k] + 0.5 * duty)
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
    def targets(self, root_ground, psi, toes, bob=0.0, pitch=0.0, lift_front=0.0, lift_hind=0.0, roll=None):
        """Targets (F, 43, 3) and weights (F, 43): trunk, head and tail follow the body frame."""
        X, F = self.X, self.F
        R = _yaw(psi)
        if np.any(pitch):
            R = R @ _pitch(pitch)
        if roll is not None:
            R = R @ _roll(roll)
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
        return tgt, np.repeat(_stance_weights()[None], F, axis=0)


def _stance_weights() -> np.ndarray:
    """(43,) IK weights of the standing targets: the trunk firmly, head and tail loosely, the toes most."""
    w = np.zeros(NUM_JOINTS)
    for name, wt in (("root", 3.0), ("spine01", 1.0), ("spine02", 2.0), ("lLeg", 1.0), ("rLeg", 1.0),
                     ("lShoulder", 0.5), ("rShoulder", 0.5), ("head", 0.5), ("nose", 0.3),
                     ("tailBase", 0.3), ("tail3", 0.1), ("tailEnd", 0.1)):
        w[J[name]] = wt
    w[[J[f] for f in FEET]] = 4.0
    return w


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
    roll: np.ndarray | None = None   # (F,) trunk roll, rad (positive: right side down); None: none


@dataclass
class _Targets:
    """What the IK solves for; an action may edit it (postures, overlays)."""
    tgt: np.ndarray             # (F, 43, 3) joint targets, m
    w: np.ndarray               # (F, 43) their weights (0: free)
    psi: np.ndarray             # (F,) heading, rad: the root's initial rotation
    pitch: np.ndarray           # (F,) trunk pitch, rad: likewise
    roll: np.ndarray | None = None   # (F,) trunk roll, rad (positive: right side down): likewise; None: 0
    steady: bool = False        # re-solve frames that fit worse than a neighbour, from its solution (`_steadied`)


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
    tgt, w = plan.targets(path.root_ground, path.psi, path.toes, path.bob, path.pitch, path.lift_front, path.lift_hind,
                          path.roll)
    return _Targets(tgt, w, path.psi, path.pitch, path.roll)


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


_TAIL = ("tail1", "tail2", "tail3", "tail4", "tail5", "tail6", "tailEnd")     # after tailBase, to the tip


def _tail_lengths(plan: _Plan) -> np.ndarray:
    """(7,) distance of each tail joint after the base along the tail, m."""
    X = plan.X
    return np.cumsum(np.linalg.norm(np.diff(X[[J["tailBase"]] + [J[n] for n in _TAIL]], axis=0), axis=1))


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
    body = _sitting(plan, _blend_in(plan.t))
    _turn_head(plan, body)
    return body, ()


def _sitting(plan: _Plan, blend: np.ndarray, tilt_deg: float = 40.0) -> _Targets:
    """The standing targets blended (blend (F, 1, 1): 0 standing, 1 sitting) into sitting (see _sit), the back
    tilted up tilt_deg."""
    body = _targets(plan, _body_path(plan))
    X, F, leg, psi, tgt, w = plan.X, plan.F, plan.leg, body.psi, body.tgt, body.w
    pose = tgt.copy()
    d = np.linalg.norm(X[J["spine02"]] - X[0])
    s2 = tgt[:, J["spine02"]]
    back = np.stack([np.sin(psi), np.zeros(F), np.cos(psi)], -1)            # heading direction
    root = s2 - d * (np.cos(np.radians(tilt_deg)) * back + [0.0, np.sin(np.radians(tilt_deg)), 0.0])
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
    body.pitch = -np.radians(tilt_deg) * blend[:, 0, 0]
    body.tgt = tgt + blend * (pose - tgt)
    return body


def _sit_tilt(plan: _Plan) -> float:
    """The back's tilt (deg) that sits the hips a third of the leg above the floor, at most sit's 40: a long
    back (a dachshund's) tilted 40 degrees about the withers would put the hips into the floor. (sit itself
    keeps its 40 degrees, so that its clips stay as they were.)"""
    X = plan.X
    d = np.linalg.norm(X[J["spine02"]] - X[0])
    return float(min(40.0, np.degrees(np.arcsin(np.clip((X[J["spine02"], 1] - plan.leg / 3) / d, -1.0, 1.0)))))


def _sit_stand(plan: _Plan):
    """Sit down, sit a random while looking about, and get up again (sit's pose, the tail on the floor)."""
    T, t = plan.spec.seconds, plan.t
    up = plan.rng.uniform(0.55, 0.7) * T
    down = 0.3 * T
    blend = _smoothstep((t - 0.05 * T) / down) * (1.0 - _smoothstep((t - up) / (0.95 * T - up)))
    body = _sitting(plan, blend[:, None, None], _sit_tilt(plan))
    _turn_head(plan, body)
    _tail_down(plan, body, blend[:, None])
    return body, ()


def _scratch(plan: _Plan):
    """Sit and scratch behind an ear (a random side) with the hind paw of that side: the paw comes up to the
    ear, the head turns and bows to meet it, the paw strokes fast (5-7 Hz), then goes down again. The back
    tilts less than sit's for a long dog (`_sit_tilt`), the tail lies on the floor."""
    T, t, rng, X, leg, fl = plan.spec.seconds, plan.t, plan.rng, plan.X, plan.leg, plan.flesh
    sitting = _smoothstep((t - 0.05 * T) / (0.25 * T))
    body = _sitting(plan, sitting[:, None, None], _sit_tilt(plan))
    tgt, w, psi, F = body.tgt, body.w, body.psi, plan.F
    s = rng.choice(("l", "r"))
    side = 1.0 if s == "l" else -1.0
    left = np.stack([np.cos(psi), np.zeros(F), -np.sin(psi)], -1)
    fwd = np.stack([np.sin(psi), np.zeros(F), np.cos(psi)], -1)
    start, stop = 0.35 * T, rng.uniform(0.7, 0.8) * T
    lift = (_smoothstep((t - start) / (0.12 * T)) * (1.0 - _smoothstep((t - stop) / (0.95 * T - stop))))[:, None]
    # the head turns towards the paw's side and bows, about the base of the neck
    head = [J[n] for n in ("neck02", "neck03", "neck04", "head", "nose", "lEarInner", "rEarInner")]
    base = tgt[:, J["neck01"]]
    tgt[:, head] = _rotate_about(tgt[:, head], base, np.array([0.0, 1.0, 0.0]), side * np.radians(50.0) * lift[:, 0])
    for f in np.flatnonzero(lift[:, 0] > 0):
        tgt[f, head] = _rotate_about(tgt[f:f + 1, head], base[f:f + 1], left[f], np.radians(25.0) * lift[f])[0]
    # the paw behind and below the ear; the hock below and behind the paw by the shoulder, the stifle forward
    # by the chest: the whole leg placed, so that the IK bends it the one natural way in every frame
    up = np.array([0.0, 1.0, 0.0])
    ear = tgt[:, J[f"{s}EarInner"]] + side * fl.head * left - 0.2 * leg * fwd - 0.15 * leg * up
    w[:, J["head"]] = np.maximum(w[:, J["head"]], 2.0 * lift[:, 0])
    chain = [J[f"{s}{n}"] for n in ("Leg", "LowerLeg", "Ankle", "Toe")]
    thigh, shin, foot = np.linalg.norm(np.diff(X[chain], axis=0), axis=1)
    hip = tgt[:, J["root"]] + side * abs(X[chain[0], 0]) * left
    hock = ear - foot * (0.8 * fwd + 0.6 * up)
    hock = hip + (hock - hip) * np.minimum(1.0, 0.95 * (thigh + shin) / np.linalg.norm(hock - hip, axis=1))[:, None]
    paw = hock + foot * (0.8 * fwd + 0.6 * up)
    stifle = _knee(hip, hock, thigh, shin, fwd) + side * 0.1 * thigh * left      # out past the elbow
    hz = rng.uniform(5.0, 7.0)
    stroke = 0.05 * leg * np.sin(2 * np.pi * hz * t)[:, None] * (up - 0.5 * fwd)   # the lower leg, up and down the neck
    for j, q, wt in ((chain[1], stifle + 0.5 * stroke, 1.0), (chain[2], hock + stroke, 1.0),
                     (chain[3], paw + stroke, 2.0)):
        tgt[:, j] += lift * (q - tgt[:, j])
        w[:, j] = np.maximum(w[:, j] * (1.0 - lift[:, 0]), wt * lift[:, 0])
    _tail_down(plan, body, sitting[:, None])
    body.steady = True                                       # a leg that far from standing, stroking: a frame may flip
    return body, ()


def _knee(hip, foot, upper, lower, ahead):
    """(F, 3) where the middle joint of a two-bone limb goes to put its end at foot (clamped to reach), bent
    towards `ahead` (F, 3)."""
    d = foot - hip
    dist = np.clip(np.linalg.norm(d, axis=1), 1e-6, 0.999 * (upper + lower))
    u = d / np.linalg.norm(d, axis=1, keepdims=True)
    along = (upper ** 2 - lower ** 2 + dist ** 2) / (2 * dist)
    out = ahead - (ahead * u).sum(1, keepdims=True) * u
    out /= np.maximum(np.linalg.norm(out, axis=1, keepdims=True), 1e-9)
    return hip + along[:, None] * u + np.sqrt(np.maximum(upper ** 2 - along ** 2, 0.0))[:, None] * out


def _tail_down(plan: _Plan, body: _Targets, blend: np.ndarray) -> None:
    """Sitting, the tail lies on the floor behind (blend (F, 1): how much)."""
    fl, tgt, w = plan.flesh, body.tgt, body.w
    base = tgt[:, J["tailBase"]]
    back = -np.stack([np.sin(body.psi), np.zeros(plan.F), np.cos(body.psi)], -1)
    for n, r in zip(_TAIL, _tail_lengths(plan)):
        q = base + r * (0.6 * back - [0.0, 0.8, 0.0])
        q[:, 1] = np.maximum(q[:, 1], fl.limb)
        tgt[:, J[n]] += blend * (q - tgt[:, J[n]])
        w[:, J[n]] = np.maximum(w[:, J[n]], 0.3)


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


def _turn_sharp(plan: _Plan):
    """Trot, and turn back in mid-clip: a U-turn in two or three strides (0.9-1.2 s for a beagle) about the middle
    of the back (to the --turn side, else a random one), slowing to 70% and leaning into it."""
    T, rng = plan.spec.seconds, plan.rng
    sign = np.sign(plan.turn) if plan.turn else rng.choice((-1.0, 1.0))
    period = _GAITS["trot"]["stride"] * plan.leg / max(plan.speed, 1e-6)
    dur = min(rng.uniform(2.0, 2.7) * period, 0.5 * T)      # in strides: as sharp for a great dane as for a beagle
    plan.pivot = 0.5 * float(plan.X[J["spine02"], 2] - plan.X[0, 2])
    u = lambda t: (t - 0.5 * T) / dur + 0.5                 # 0..1 through the turn
    bump = lambda t: np.sin(np.pi * np.clip(u(t), 0, 1))
    # short quick steps through the turn: at the trot's usual rate a planted foot would be left far behind
    # by the turning body, and the legs would cross
    plan.profile = lambda t: (sign * np.pi * _smoothstep(u(t)), 1.0 - 0.3 * bump(t), 1.0 + 2.0 * bump(t))
    path = _body_path(plan)
    rate = np.gradient(path.psi, plan.t) if plan.F > 1 else np.zeros(plan.F)
    speed = plan.speed * plan.profile(plan.t)[1]
    path.roll = -0.5 * np.arctan(speed * rate / GRAVITY)    # lean in (turning left, psi rising: left side down)
    body = _targets(plan, path)
    # the back bends into the turn: withers, neck and head swing round ahead of the hips
    bend = np.clip(0.08 * rate, -0.4, 0.4)
    fore = [J[n] for n in ("spine02", "lShoulder", "rShoulder", "neck01", "neck02", "neck03", "neck04", "head", "nose")]
    body.tgt[:, fore] = _rotate_about(body.tgt[:, fore], body.tgt[:, J["spine01"]], np.array([0.0, 1.0, 0.0]), bend)
    return body, ()


def _gallop(plan: _Plan):
    """Rotary gallop (`_GAITS["gallop"]`): the back flexes and extends once a stride, the hips drawn up towards
    the withers and the loin arched while the hind legs swing under the body (gathered, just before they land),
    stretched out after they push off (extended); the trunk pitches nose up as the hind legs push and one bound
    a stride lifts it. Amplitudes are seeded per clip: 4-8 % of a leg for the spine, 5-10 degrees of pitch."""
    path = _body_path(plan)
    t, leg, rng = plan.t, plan.leg, plan.rng
    g = _GAITS["gallop"]
    freq = plan.speed / (g["stride"] * leg)
    s = freq * t + rng.uniform(0.0, 0.05)                         # strides done; 0 = the left hind lands
    flex = np.cos(2 * np.pi * (s - 0.9))                          # +1 gathered (s 0.9), -1 extended (s 0.4)
    path.pitch = np.radians(rng.uniform(5.0, 10.0)) * np.cos(2 * np.pi * (s - 0.7))    # nose up at s 0.2
    path.bob = rng.uniform(0.03, 0.06) * leg * np.cos(2 * np.pi * (s - 0.35))         # highest in the extended bound
    body = _targets(plan, path)
    fwd = np.stack([np.sin(body.psi), np.zeros(plan.F), np.cos(body.psi)], -1)
    draw = rng.uniform(0.04, 0.08) * leg * flex                  # hips forward when gathered, back when extended
    for name in ("root", "tailBase", "lLeg", "rLeg"):
        body.tgt[:, J[name]] += draw[:, None] * fwd
    body.tgt[:, J["spine01"]] += 0.5 * draw[:, None] * fwd
    body.tgt[:, J["spine01"], 1] += 1.5 * np.abs(draw) * (flex > 0)   # the loin arches up, gathered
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


# ---- far postures (lying, bowing, rearing): keyframed poses of the whole body
#
# Standing actions edit the standing targets; lying on a side or on the back is too far from standing for that.
# These actions are a few keyframes instead: a `_Pose` holds targets in the trunk's own frame plus where the
# trunk is (height, roll, pitch); `_keyframes` blends from key to key and puts the result in the world.
# Joint targets in the trunk's frame move with the roll (a leg "below the trunk" is sideways when the dog lies
# on its side); `_Pose.put` places a joint on the floor or anywhere else in the ground frame instead.


@dataclass(frozen=True)
class _Flesh:
    """Sizes of the dog's mesh around its skeleton, m: how far from the floor a lying joint rests."""
    half_width: float           # the trunk's half width: the spine's height when lying on a side
    chest: float                # from the withers (spine02) down to the bottom of the chest
    back: float                 # from the spine up to the top of the back: its height lying on the back
    head: float                 # the head's half width
    limb: float                 # a forearm's radius


def _flesh(dog: Dog) -> _Flesh:
    """Measured on the standing mesh, each part from the vertices its bone moves most."""
    X, V, bone = dog.neutral_joints, dog.neutral_vertices, dog.weights.argmax(1)
    trunk = np.isin(bone, [J["root"], J["spine01"], J["spine02"]])
    head, arm = bone == J["head"], bone == J["lForearm"]
    hips = float(X[0, 1])                                   # sizes for a mesh without such vertices
    return _Flesh(half_width=float(np.abs(V[trunk, 0]).max()) if trunk.any() else 0.3 * hips,
                  chest=float(X[J["spine02"], 1] - V[trunk, 1].min()) if trunk.any() else 0.5 * hips,
                  back=float(V[trunk, 1].max() - X[J["spine02"], 1]) if trunk.any() else 0.15 * hips,
                  head=float(np.abs(V[head, 0] - X[J["head"], 0]).max()) if head.any() else 0.1 * hips,
                  limb=float(0.5 * np.ptp(V[arm, 0])) if arm.any() else 0.05 * hips)


@dataclass
class _Pose:
    """One keyframe. local (43, 3): joint targets relative to the root in the trunk's frame (x left, y up,
    z forward before the trunk turns; standing: X - X[root]); w (43,): their IK weights; the trunk: the root's
    height above the floor, roll about the long axis (positive: right side down), pitch (positive: nose down),
    and how far it is ahead of where it stood (m, along the heading)."""
    local: np.ndarray
    w: np.ndarray
    height: float
    roll: float = 0.0
    pitch: float = 0.0
    forward: float = 0.0
    placed: np.ndarray | None = None   # (43,) bool: joints `put` in the ground frame (blended there, not in the
                                       # trunk's); None: none yet

    def __post_init__(self):
        if self.placed is None:
            self.placed = np.zeros(NUM_JOINTS, dtype=bool)

    def copy(self) -> "_Pose":
        return _Pose(self.local.copy(), self.w.copy(), self.height, self.roll, self.pitch, self.forward,
                     self.placed.copy())

    def _origin(self) -> np.ndarray:
        return np.array([0.0, self.height, self.forward])

    def put(self, name: str, point, weight: float | None = None) -> None:
        """Target joint `name` at `point` of the ground frame (from the root's ground point where the dog stood:
        x left, y up from the floor, z forward), whatever the trunk's roll, pitch and position."""
        R = _pitch(np.array(self.pitch)) @ _roll(np.array(self.roll))
        self.local[J[name]] = (np.asarray(point, dtype=float) - self._origin()) @ R
        self.placed[J[name]] = True
        if weight is not None:
            self.w[J[name]] = weight

    def ground(self, name: str) -> np.ndarray:
        """Where joint `name`'s target is in the ground frame."""
        R = _pitch(np.array(self.pitch)) @ _roll(np.array(self.roll))
        return R @ self.local[J[name]] + self._origin()


def _keyframes(plan: _Plan, keys: list[tuple[float, _Pose]]) -> _Targets:
    """Targets through timed poses (times in s, rising): each pose held at its time, eased (smoothstep) from one to
    the next, the first before its time, the last after."""
    times = np.array([k for k, _ in keys])
    i0 = np.clip(np.searchsorted(times, plan.t, side="right") - 1, 0, len(keys) - 1)
    i1 = np.minimum(i0 + 1, len(keys) - 1)
    s = np.where(i1 > i0, _smoothstep((plan.t - times[i0]) / np.maximum(times[i1] - times[i0], 1e-9)), 0.0)
    mix = lambda a: a[i0] + (a[i1] - a[i0]) * s.reshape((-1,) + (1,) * (a.ndim - 1))
    local, w = (mix(np.stack([getattr(p, f) for _, p in keys])) for f in ("local", "w"))
    height, roll, pitch, forward = (mix(np.array([getattr(p, f) for _, p in keys]))
                                    for f in ("height", "roll", "pitch", "forward"))
    # the IK's first guess aims a joint only where its target is weighted in every frame of the clip: a joint
    # some key leaves free keeps a faint pull to its place in that key's frame (else the guess, and with it the
    # solution, of the other frames differ: shoulders slid 20 cm in a curl)
    w = np.where(w.max(0) > 0, np.maximum(w, 1e-3), 0.0)
    # these postures stay where the dog stood, facing +z (--speed and --turn do not apply): the ground frame
    # is the world
    psi = np.zeros(plan.F)
    root = np.stack([np.zeros(plan.F), height, forward], -1)
    tgt = root[:, None] + np.einsum("fij,fkj->fki", _pitch(pitch) @ _roll(roll), local)
    # a joint placed on the floor (or anywhere in the ground frame) by either key goes straight from one place to
    # the other (a paw slides out along the floor), not round with the trunk's roll and pitch
    placed = np.stack([p.placed for _, p in keys])
    placed = placed[i0] | placed[i1]
    where = mix(np.stack([p.local @ (_pitch(np.array(p.pitch)) @ _roll(np.array(p.roll))).T + p._origin()
                          for _, p in keys]))
    tgt = np.where(placed[..., None], where, tgt)
    # between keys a limb may be blended through the floor (a leg folded under a dog rolling onto it): the
    # floor pushes it out; no target lies deeper than a paw's radius
    tgt[..., 1] = np.maximum(tgt[..., 1], plan.X[[J[f] for f in FEET], 1].min())
    return _Targets(tgt, w, psi, pitch, roll, steady=True)


# lying, the legs bend far from standing and the IK would rather slide a shoulder blade out than bend a joint
# past its range: held harder to their place on the withers, the shoulders keep the legs' bends in the joints
_LYING_SHOULDER = 2.0


def _stand(plan: _Plan) -> _Pose:
    """Standing, as the standing actions' targets."""
    X = plan.X
    return _Pose(X - X[0], _stance_weights(), float(X[0, 1]))


def _sternal(plan: _Plan) -> _Pose:
    """Lying on the chest (sternal recumbency): chest on the floor, forearms flat in front of it, hocks on the
    floor beside the hips, the head up. (lie_down ends close to this; its targets are its own.)"""
    X, leg, fl = plan.X, plan.leg, plan.flesh
    p = _stand(plan)
    drop = X[J["spine02"], 1] - fl.chest                          # the chest rests on the floor
    p.height -= drop
    p.local[[J["head"], J["nose"]], 1] -= 0.15 * drop             # the head a little lower than standing
    p.w[[J["lShoulder"], J["rShoulder"]]] = _LYING_SHOULDER
    for s in ("l", "r"):
        elbow = X[J[f"{s}Forearm"]] * [1, 0, 1] + [0.0, fl.limb, -0.1 * leg]
        fore = np.linalg.norm(X[J[f"{s}Wrist"]] - X[J[f"{s}Forearm"]])
        paw = np.linalg.norm(X[J[f"{s}Finger"]] - X[J[f"{s}Wrist"]])
        p.put(f"{s}Forearm", elbow, 2.0)
        p.put(f"{s}Wrist", elbow + [0.0, 0.0, fore], 1.0)
        p.put(f"{s}Finger", elbow + [0.0, X[J[f"{s}Finger"], 1] - fl.limb, fore + paw])
        # hocks on the floor beside the hips, hind paws forward along the belly
        side = np.sign(X[J[f"{s}Leg"], 0])
        hock = np.array([side * fl.half_width, fl.limb, X[0, 2] - 0.2 * leg])
        foot = np.linalg.norm(X[J[f"{s}Toe"]] - X[J[f"{s}Ankle"]])
        p.put(f"{s}Ankle", hock, 2.0)
        p.put(f"{s}Toe", hock + [0.0, X[J[f"{s}Toe"], 1] - fl.limb, foot])
    _tail_on_floor(plan, p)
    return p


def _tail_on_floor(plan: _Plan, p: _Pose) -> None:
    """The tail lies along the floor behind the dog."""
    base = p.ground("tailBase")
    along = _tail_lengths(plan)
    for n, r in zip(_TAIL, along):
        q = base + [0.0, 0.0, -r]
        q[1] = max(base[1] * (1 - r / along[-1]) ** 2, 0.3 * plan.flesh.limb)   # curving down to the floor
        p.put(n, q, 0.3 if n in ("tail3", "tailEnd") else 0.0)


def _side(plan: _Plan, side: float, head_up: bool, reach: np.ndarray, stretch: float = 0.9) -> _Pose:
    """Lying on one side (lateral recumbency; side +1: the right side down, -1: the left): the trunk rolled onto
    its flank, the legs out sideways (still below the trunk in its own frame), the lower pair on the floor, the
    upper pair resting on them; the head on the floor, or lifted. reach (4,): each leg's swing forward (rad);
    stretch: the toe's distance from the hip or shoulder, a fraction of standing's."""
    X, leg, fl = plan.X, plan.leg, plan.flesh
    p = _stand(plan)
    p.roll = side * np.pi / 2
    p.height = fl.half_width
    p.w[[J["lShoulder"], J["rShoulder"]]] = _LYING_SHOULDER
    floor_x = -side * p.height                              # in the trunk's frame the floor is the plane x = floor_x
    for k, (foot, top) in enumerate(zip(FEET, ("lShoulder", "rShoulder", "lLeg", "rLeg"))):
        hip = X[J[top]] - X[0]
        limb = X[J[foot]] - X[0] - hip
        c, s_ = np.cos(reach[k]), np.sin(reach[k])
        toe = hip + stretch * np.array([0.0, c * limb[1] - s_ * limb[2], s_ * limb[1] + c * limb[2]])
        lower = (k % 2 == 1) == (side > 0)                      # the right legs lie under when the right side is down
        toe[0] = floor_x + side * (X[J[foot], 1] + (0.0 if lower else 2.0 * fl.limb))
        p.local[J[foot]] = toe
        p.w[J[foot]] = 2.0
    if head_up:                                              # raised: the neck bends up, away from the floor
        for n, lift in (("neck04", 0.5), ("head", 1.0), ("nose", 1.0)):
            p.local[J[n], 0] = side * lift * 0.35 * leg
    else:                                                    # the side of the head on the floor
        p.local[J["head"], 0] = floor_x + side * fl.head
        p.local[J["nose"], 0] = floor_x + side * 0.6 * fl.head
        p.local[J["head"], 1] -= 0.3 * (X[J["head"], 1] - X[J["neck01"], 1])
    p.w[J["head"]], p.w[J["nose"]] = 1.0, 1.0
    _tail_on_floor(plan, p)
    return p


def _lie_side(plan: _Plan):
    """Lie on one side: from lying on the chest, flop over (a random side) with the legs out; the head rests on
    the floor, lifts a while (random times) and lies down again."""
    T, rng = plan.spec.seconds, plan.rng
    side = rng.choice((-1.0, 1.0))
    reach = rng.uniform(-0.3, 0.5, 4) * [1, 1, 0.6, 0.6]      # front legs reach forward more than hind ones
    sternal = _sternal(plan)
    down = _side(plan, side, False, reach)
    up = _side(plan, side, True, reach)
    t_up = rng.uniform(0.5, 0.7) * T
    t_down = t_up + rng.uniform(0.2, 0.35) * T
    keys = [(0.1 * T, sternal), (0.4 * T, down), (t_up, down), (t_up + 0.1 * T, up), (t_down, up),
            (t_down + 0.1 * T, down)]
    return _keyframes(plan, keys), ()


def _fold_legs(plan: _Plan, p: _Pose, fold: np.ndarray) -> None:
    """Fold the legs up against the trunk (in its frame): each toe `fold` (4,) of the way from standing towards
    its hip or shoulder, and a little forward."""
    X = plan.X
    for k, (foot, top) in enumerate(zip(FEET, ("lShoulder", "rShoulder", "lLeg", "rLeg"))):
        p.local[J[foot]] = (X[J[top]] - X[0] + (1.0 - fold[k]) * (X[J[foot]] - X[J[top]])
                            + [0.0, 0.0, 0.3 * fold[k] * plan.leg])
        p.local[J[foot], 0] = X[J[foot], 0] - X[0, 0]        # as wide apart as standing: folded legs do not cross
        p.w[J[foot]] = 2.0
        p.placed[J[foot]] = False


def _back(plan: _Plan, fold: np.ndarray) -> _Pose:
    """Lying on the back (the trunk rolled over), the legs folded in the air (`_fold_legs`), the back of the head
    on the floor."""
    X, fl = plan.X, plan.flesh
    p = _stand(plan)
    p.roll, p.height = np.pi, fl.back
    p.w[[J["lShoulder"], J["rShoulder"]]] = _LYING_SHOULDER
    _fold_legs(plan, p, fold)
    # in the trunk's frame the floor is now above the spine (y = height): the neck stretches straight out
    # along it, the muzzle tipped up
    chain = [J[n] for n in ("spine02", "neck01", "neck02", "neck03", "neck04", "head")]
    neck = np.linalg.norm(np.diff(X[chain], axis=0), axis=1).sum()
    skull = np.linalg.norm(X[J["nose"]] - X[J["head"]])
    p.local[J["head"]] = p.local[J["spine02"]] + [0.0, 0.0, neck]
    p.local[J["nose"]] = p.local[J["head"]] + skull * np.array([0.0, -0.3, 0.95])
    p.w[J["head"]], p.w[J["nose"]] = 0.5, 0.5
    _tail_on_floor(plan, p)
    return p


def _roll_over(plan: _Plan):
    """Roll over: from lying on one side, fold the legs, roll onto the back (a random pause there, legs in the
    air) and on over onto the other side, and stretch the legs out again. The legs fold before the roll and
    open after it: rolling with legs held still is a turn of the whole body the IK follows frame by frame."""
    T, rng = plan.spec.seconds, plan.rng
    side = rng.choice((-1.0, 1.0))
    reach = rng.uniform(-0.3, 0.5, 4) * [1, 1, 0.6, 0.6]
    fold = rng.uniform(0.3, 0.6, 4)
    start = _side(plan, side, False, reach, stretch=0.7)
    end = _side(plan, -side, bool(rng.uniform() < 0.5), reach[[1, 0, 3, 2]], stretch=0.7)
    end.roll += side * 2 * np.pi                             # keep rolling the same way: from 90 over 180 to 270
    tucked, tucked_end = start.copy(), end.copy()
    _fold_legs(plan, tucked, fold)
    _fold_legs(plan, tucked_end, fold)
    pause = rng.uniform(0.0, 0.1) * T
    back = _back(plan, fold)
    keys = [(0.1 * T, start), (0.25 * T, tucked), (0.5 * T - pause, back), (0.5 * T + pause, back),
            (0.75 * T, tucked_end), (0.9 * T, end)]
    return _keyframes(plan, keys), ()


def _curled(plan: _Plan, c: float, bend: float) -> _Pose:
    """Lying curled (c +1: round towards the left, -1: the right) by `bend` (0: lying straight on the chest, 1:
    every joint of the back, neck and head turned by its full range): tipped onto a hip, the legs folded as when
    lying on the chest, the tail wrapped round towards the nose.

    The ring is built joint by joint within the skeleton's ranges: the back bends at spine01 and spine02 (40
    degrees at most), the neck and head turn the rest of the way round. The nose is asked a little further, to
    the tail base: the IK takes it as far as the (soft) ranges let it."""
    X, leg, fl = plan.X, plan.leg, plan.flesh
    p = _stand(plan)
    # tipped a little onto a hip: the trunk rests between its height on the chest and on a side
    p.roll = c * 0.35 * min(bend, 1.0)
    p.height = fl.chest + (fl.half_width - fl.chest) * abs(p.roll) / (np.pi / 2)
    ahead = lambda a: np.array([np.sin(a), 0.0, np.cos(a)])  # a direction on the floor, a rad to the left of forward
    flat = lambda a, b: np.linalg.norm((X[J[b]] - X[J[a]]) * [1.0, 0.0, 1.0])
    turns = np.radians([20.0, 20.0, 35.0, 35.0, 35.0, 35.0, 45.0]) * bend * c
    heading = np.cumsum(np.concatenate([[0.0], turns]))     # of each segment: root to spine01 straight, then turning
    chain = ("root", "spine01", "spine02", "neck01", "neck02", "neck03", "neck04", "head", "nose")
    q = np.array([0.0, p.height, 0.0])
    for k, (a, b) in enumerate(zip(chain[:-1], chain[1:])):
        q = q + flat(a, b) * ahead(heading[k])
        q[1] = p.height if b in ("spine01", "spine02") else max(q[1] - 0.2 * flat(a, b), 1.2 * fl.head)
        if b == "nose":
            q = q + 0.3 * min(bend, 1.0) * (p.ground("tailBase") * [1.0, 0.0, 1.0] + [0.0, q[1], 0.0] - q)
        if b != "neck01":
            p.put(b, q, {"spine01": 1.0, "spine02": 2.0}.get(b, 0.3 if b.startswith("neck") else 2.0))
    # the legs folded as when lying on the chest: the front ones (and the shoulder blades) turned with the withers
    sternal = _sternal(plan)
    turn = _yaw(np.array(heading[2]))
    for s in ("l", "r"):
        for n in ("Shoulder", "Forearm", "Wrist", "Finger"):
            q = p.ground("spine02") + turn @ (sternal.ground(s + n) - sternal.ground("spine02"))
            if n != "Shoulder":                              # on the floor as before; the shoulders ride on the withers
                q[1] = sternal.ground(s + n)[1]
            p.put(s + n, q, max(sternal.w[J[s + n]], 1.0))
        for n in ("Ankle", "Toe"):
            p.put(s + n, sternal.ground(s + n), sternal.w[J[s + n]])
    # the tail wraps round the hips towards the nose, in the plane of the tipped hips (a circle's arc)
    along = _tail_lengths(plan)
    base = p.local[J["tailBase"]]
    for n, r in zip(_TAIL, along / along[-1]):
        a = c * np.pi * (1.0 - 0.7 * r * min(bend, 1.0))     # from pointing back round towards forward
        p.local[J[n]] = base + 0.5 * along[-1] * (ahead(a) - ahead(c * np.pi)) - [0.0, 0.3 * along[-1] * r, 0.0]
        p.w[J[n]] = 0.5 if n in ("tail3", "tailEnd") else 0.1
    return p


def _curl_up(plan: _Plan):
    """Lie curled up: from lying on the chest, curl round (a random side, a random tightness) by way of two
    half-curled poses, so that the head swings round beside the body rather than straight through it."""
    T, rng = plan.spec.seconds, plan.rng
    c, tight = rng.choice((-1.0, 1.0)), rng.uniform(0.95, 1.05)
    keys = [(0.1 * T, _sternal(plan))] + [(t * T, _curled(plan, c, u * tight))
                                          for t, u in ((0.23, 0.33), (0.36, 0.67), (0.5, 1.0))]
    return _keyframes(plan, keys), ()


def _planted(plan: _Plan, p: _Pose, feet=FEET, weight: float = 4.0) -> None:
    """Keep these toes where they stood (on the floor), wherever the trunk goes."""
    for k, foot in enumerate(FEET):
        if foot in feet:
            p.put(foot, plan.home[k], weight)


def _forearms_down(plan: _Plan, p: _Pose, elbow_z: float, elbow_y: float) -> None:
    """Forearms flat on the floor pointing forward: elbows at elbow_z (ground frame) and height elbow_y."""
    X = plan.X
    for s in ("l", "r"):
        fore = np.linalg.norm(X[J[f"{s}Wrist"]] - X[J[f"{s}Forearm"]])
        paw = np.linalg.norm(X[J[f"{s}Finger"]] - X[J[f"{s}Wrist"]])
        wrist_y = 1.3 * X[J[f"{s}Hand"], 1]                  # the pastern's flesh on the floor under it
        elbow = np.array([X[J[f"{s}Forearm"], 0], elbow_y, elbow_z])
        p.put(f"{s}Forearm", elbow, 2.0)
        p.put(f"{s}Wrist", [elbow[0], wrist_y, elbow_z + np.sqrt(max(fore ** 2 - (elbow_y - wrist_y) ** 2, 0.0))], 1.0)
        p.put(f"{s}Finger", p.ground(f"{s}Wrist") + [0.0, X[J[f"{s}Finger"], 1] - wrist_y, paw], 4.0)


def _pitched(plan: _Plan, hips: float, withers: float, forward: float = 0.0) -> _Pose:
    """Standing pose with the trunk pitched so that the root is `hips` and the withers `withers` above the floor
    (the head and tail pitch with it until an action moves them); the feet are the action's to place."""
    X = plan.X
    p = _stand(plan)
    d = np.linalg.norm(X[J["spine02"]] - X[0])
    p.height, p.forward = hips, forward
    p.pitch = float(np.arcsin(np.clip((hips - withers) / d, -1.0, 1.0)))
    return p


def _head_up(plan: _Plan, p: _Pose, lift: float) -> None:
    """Hold the head up, whatever the trunk's pitch: its rise above the withers `lift` times standing's, the
    muzzle as when standing."""
    X = plan.X
    s2 = p.ground("spine02")
    head = s2 + (X[J["head"]] - X[J["spine02"]]) * [1.0, lift, 1.0]
    p.put("head", head, 1.0)
    p.put("nose", head + (X[J["nose"]] - X[J["head"]]), 0.5)


def _play_bow(plan: _Plan):
    """Play bow: elbows and forearms on the floor, chest low, hind legs straight with the hips high, head up,
    tail up and wagging fast; held a random while, then up again."""
    T, rng, X, leg, fl = plan.spec.seconds, plan.rng, plan.X, plan.leg, plan.flesh
    low = fl.chest * rng.uniform(1.0, 1.15)                  # the chest just off the floor
    bow = _pitched(plan, hips=1.05 * X[0, 1], withers=low)
    _planted(plan, bow, FEET[2:])
    _forearms_down(plan, bow, X[J["lShoulder"], 2] + 0.1 * leg, fl.limb)
    _head_up(plan, bow, lift=1.0)
    t_in, t_out = rng.uniform(0.3, 0.4) * T, rng.uniform(0.65, 0.8) * T
    keys = [(0.1 * T, _stand(plan)), (t_in, bow), (t_out, bow), (0.95 * T, _stand(plan))]
    return _keyframes(plan, keys), ()


def _stretch_forward(plan: _Plan):
    """Forward stretch (the bow's slow relative): front legs stretched far forward along the floor, chest down
    between them, hips high on straight hind legs; held."""
    T, rng, X, leg, fl = plan.spec.seconds, plan.rng, plan.X, plan.leg, plan.flesh
    reach = rng.uniform(0.75, 0.9) * np.linalg.norm(X[J["lFinger"]] - X[J["lShoulder"]])
    p = _pitched(plan, hips=1.05 * X[0, 1], withers=0.9 * fl.chest, forward=-0.1 * leg)
    _planted(plan, p, FEET[2:])
    for s in ("l", "r"):
        shoulder = p.ground(f"{s}Shoulder")
        paw = np.linalg.norm(X[J[f"{s}Finger"]] - X[J[f"{s}Wrist"]])
        finger = np.array([X[J[f"{s}Finger"], 0], X[J[f"{s}Finger"], 1], shoulder[2] + reach])
        p.put(f"{s}Finger", finger, 4.0)
        p.put(f"{s}Wrist", finger + [0.0, 1.3 * X[J[f"{s}Hand"], 1] - X[J[f"{s}Finger"], 1], -paw], 1.0)
    _head_up(plan, p, lift=rng.uniform(0.0, 0.6))
    keys = [(0.1 * T, _stand(plan)), (0.5 * T, p)]
    return _keyframes(plan, keys), ()


def _stretch_back(plan: _Plan):
    """Back stretch: the body shifts forward over the front paws and sinks at the rear, the hind legs stretched
    out behind (hocks low, toes far back), head raised; held."""
    T, rng, X, leg = plan.spec.seconds, plan.rng, plan.X, plan.leg
    shift = rng.uniform(0.2, 0.3) * leg
    p = _pitched(plan, hips=0.75 * X[0, 1], withers=0.9 * X[J["spine02"], 1], forward=shift)
    _planted(plan, p, FEET[:2])
    for k, (toe, hock) in enumerate((("lToe", "lAnkle"), ("rToe", "rAnkle"))):
        back = plan.home[2 + k] - [0.0, 0.0, rng.uniform(0.45, 0.6) * leg]
        p.put(toe, back, 4.0)
        p.put(hock, back + [0.0, 0.25 * leg, 0.25 * leg], 1.0)
    _head_up(plan, p, lift=1.3)
    keys = [(0.1 * T, _stand(plan)), (0.5 * T, p)]
    return _keyframes(plan, keys), ()


def _rear_up(plan: _Plan):
    """Rear up on the hind legs, the trunk pitched up 45-65 degrees over hind feet that step under it (the trunk
    moves back over them: balance), forelegs folded with the paws hanging in front of the chest (how far, and
    the head's lift, random); then down again. (Paws on an obstacle instead would need one in front of the
    standing dog yet within reach of its rearing paws: for most dogs no box is both.)"""
    T, rng, X, leg = plan.spec.seconds, plan.rng, plan.X, plan.leg
    d = np.linalg.norm(X[J["spine02"]] - X[0])
    angle = np.radians(rng.uniform(45.0, 65.0))
    hips = 0.9 * X[0, 1]
    p = _pitched(plan, hips=hips, withers=hips + d * np.sin(angle), forward=-0.4 * d * np.cos(angle))
    _planted(plan, p, FEET[2:])
    fold = rng.uniform(0.45, 0.65)
    for s in ("l", "r"):
        arm = np.linalg.norm(X[J[f"{s}Finger"]] - X[J[f"{s}Shoulder"]])
        p.put(f"{s}Finger", p.ground(f"{s}Shoulder") + arm * np.array([0.0, -fold, 0.45]), 2.0)
    _head_up(plan, p, lift=rng.uniform(0.2, 0.6))
    t_up, t_down = rng.uniform(0.3, 0.4) * T, rng.uniform(0.7, 0.8) * T
    keys = [(0.1 * T, _stand(plan)), (t_up, p), (t_down, p), (0.95 * T, _stand(plan))]
    return _keyframes(plan, keys), ()


@dataclass(frozen=True)
class _Action:
    """One row of the action table: the action's function and its facts."""
    make: Callable[[_Plan], tuple[_Targets, tuple[Box, ...]]]   # plan -> (IK targets, props)
    gait: str = "walk"          # footfall pattern in _GAITS (also sets the usual speed)
    moves: bool = False         # travels along its path; else speed 0 (feet step only to turn)
    speed: float = 1.0          # usual speed, times the gait's Froude speed (when moving and the spec gives none)
    wag_deg: float = 10.0       # tail wag amplitude at the tip, degrees
    wag_hz: float = 1.5         # tail wags per second
    rests: bool = False         # lies on the floor: after the IK the flesh is set down on it (`_settle`)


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
    # poses real dogs take that the actions above never reach (issue 15)
    "lie_side": _Action(_lie_side, wag_deg=5.0, rests=True),
    "curl_up": _Action(_curl_up, wag_deg=3.0, rests=True),
    "roll_over": _Action(_roll_over, wag_deg=10.0, rests=True),
    "play_bow": _Action(_play_bow, wag_deg=35.0, wag_hz=4.0),
    "stretch_forward": _Action(_stretch_forward, wag_deg=5.0),
    "stretch_back": _Action(_stretch_back, wag_deg=5.0),
    "rear_up": _Action(_rear_up),
    "sit_stand": _Action(_sit_stand),
    "scratch": _Action(_scratch),
    "turn_sharp": _Action(_turn_sharp, gait="trot", moves=True),
    "gallop": _Action(_gallop, gait="gallop", moves=True),
}
ACTIONS = tuple(_TABLE)


def _solve(dog: Dog, body: _Targets, fps: float) -> Motion:
    """IK for the targets; the root's rotation starts at the heading and pitch."""
    R = _yaw(body.psi) @ _pitch(body.pitch)
    if body.roll is not None:
        R = R @ _roll(body.roll)
    init_rot = matrix_to_rotvec(R)
    result = solve_ik_windows(dog.offsets, dog.neutral_quats, body.tgt, body.w, init_root_rotvec=init_rot,
                              init_root_pos=body.tgt[:, 0], floor=True)
    if body.steady:
        for step in (1, -1):
            result = _steadied(dog, body, result, step)
    return Motion(dog.offsets, result.quats, result.root_pos, result.translations, 1.0 / fps)


def _steadied(dog: Dog, body: _Targets, first: IKResult, step: int) -> IKResult:
    """Solve again the frames that fit their targets clearly worse than a neighbour (step 1: the frame before,
    -1: the frame after), each starting from that neighbour's solution, and keep the better. Frames are solved
    apart; in the middle of a far change of posture (rolling over, curling round) one of them now and then lands
    in another minimum (a shoulder blade slid out, a leg bent the wrong way) that its neighbour avoids."""
    near = lambda a: np.concatenate([a[:1], a[:-1]]) if step > 0 else np.concatenate([a[1:], a[-1:]])
    cost = _ik_cost(body, first)
    redo = np.flatnonzero(cost > 1.5 * near(cost) + 1.0)
    if not len(redo):
        return first
    root = quat_to_matrix(first.quats[:, 0]) @ quat_to_matrix(dog.neutral_quats[0]).T
    sub = _Targets(body.tgt[redo], body.w[redo], body.psi[redo], body.pitch[redo])
    second = solve_ik_windows(dog.offsets, dog.neutral_quats, sub.tgt, sub.w,
                              init_root_rotvec=near(matrix_to_rotvec(root))[redo],
                              init_root_pos=near(first.root_pos)[redo], init_omega=near(first.omega)[redo], floor=True)
    better = redo[_ik_cost(sub, second) < cost[redo]]
    out = [getattr(first, f).copy() for f in ("quats", "root_pos", "translations", "joints", "omega")]
    for a, f in zip(out, ("quats", "root_pos", "translations", "joints", "omega")):
        a[better] = getattr(second, f)[np.searchsorted(redo, better)]
    return IKResult(*out)


def _ik_cost(body: _Targets, r: IKResult) -> np.ndarray:
    """(F,) the IK's objective, near enough to compare two solutions of a frame: targets, joint ranges, floor,
    shoulder slide and the pull to the stance (its terms and weights, residuals in cm)."""
    wts = IKWeights()
    lim = rotation_limits()
    om = r.omega
    over = (np.maximum(lim[..., 0] - om, 0) + np.maximum(om - lim[..., 1], 0)) * dof_mask()
    return ((body.w * ((100 * (r.joints - body.tgt)) ** 2).sum(-1)).sum(1)
            + wts.limits * (over ** 2).sum((1, 2)) + wts.neutral * (om ** 2).sum((1, 2))
            + wts.floor * ((100 * np.maximum(-r.joints[..., 1], 0)) ** 2).sum(1)
            + wts.shoulder * ((100 * r.translations[:, [J["lShoulder"], J["rShoulder"]]]) ** 2).sum((1, 2)))


def generate(dog: Dog, spec: ActionSpec) -> tuple[Motion, tuple[Box, ...]]:
    """Motion of `dog` doing `spec.action` (see ACTIONS), and the props it uses (poles, a table)."""
    spec = spec.validate()
    action = _TABLE[spec.action]
    plan = _Plan(dog, spec, action)
    body, props = action.make(plan)
    _wag_tail(plan, body, action.wag_deg, action.wag_hz)      # every action wags a little
    motion = _solve(dog, body, spec.fps)
    return (_settle(dog, motion) if action.rests else motion), props


def _settle(dog: Dog, motion: Motion) -> Motion:
    """Lower (or raise) the whole body in each frame until the lowest point of its flesh touches the floor:
    a lying dog rests its weight there, whatever the targets guessed of its thickness."""
    lowest = dog.pose(motion.quats, motion.root_pos, motion.translations)[..., 1].min(1)
    root = motion.root_pos - lowest[:, None] * [0.0, 1.0, 0.0]
    return Motion(motion.offsets, motion.quats, root, motion.translations, motion.frame_time)
