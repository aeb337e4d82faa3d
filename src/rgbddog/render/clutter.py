"""Cluttered scenes for testing segmentation: walls, a room corner, a fence, a chair, a box on the
floor, a person walking past, a dog walking out of view; rendered with the project's renderer
(`scene.render_depth`, the objects as `extra` meshes) and Kinect v2 noise (`noise.apply_kinect_v2`).

The true dog mask is the dog pixels visible in the final depth (the rasteriser's dog label: whatever
is nearer hides the dog). World frame y up, metres. Objects are placed in the scene's own frame: origin
on the floor below the dog's mean root, `a` along the dog's path, `b` away from the camera, y up.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..camera import KINECT_V2, Intrinsics, look_at
from .noise import apply_kinect_v2
from .scene import box_mesh, render_depth

Mesh = tuple[np.ndarray, np.ndarray]


def panel_mesh(corner, u, v, cells: tuple[int, int] = (8, 4)) -> Mesh:
    """A flat rectangle corner + s u + t v (s, t in [0, 1]), split into cells (no huge triangle)."""
    corner, u, v = (np.asarray(x, float) for x in (corner, u, v))
    s, t = np.meshgrid(np.linspace(0, 1, cells[0] + 1), np.linspace(0, 1, cells[1] + 1), indexing="ij")
    verts = corner + s.reshape(-1, 1) * u + t.reshape(-1, 1) * v
    idx = np.arange(verts.shape[0]).reshape(cells[0] + 1, cells[1] + 1)
    a, b, c, d = idx[:-1, :-1].ravel(), idx[1:, :-1].ravel(), idx[1:, 1:].ravel(), idx[:-1, 1:].ravel()
    return verts, np.concatenate([np.stack([a, b, c], -1), np.stack([a, c, d], -1)])


def merge(meshes) -> Mesh:
    verts, faces, off = [], [], 0
    for v, f in meshes:
        verts.append(v)
        faces.append(f + off)
        off += len(v)
    return np.concatenate(verts), np.concatenate(faces)


@dataclass(frozen=True)
class Frame:
    """The scene frame: origin (3,) on the floor, unit axes a (along the path), b (away from the camera), up."""
    origin: np.ndarray
    a: np.ndarray
    b: np.ndarray
    up: np.ndarray = field(default_factory=lambda: np.array([0.0, 1.0, 0.0]))

    def world(self, p) -> np.ndarray:
        """(..., 3) scene coordinates (a, y, b) -> world points."""
        p = np.asarray(p, float)
        return self.origin + p[..., :1] * self.a + p[..., 1:2] * self.up + p[..., 2:3] * self.b

    def box(self, centre, size, yaw: float = 0.0, pitch: float = 0.0, pivot=None) -> Mesh:
        """A box of size (along a, y, b) at centre (a, y, b), turned by yaw about y and pitch about the
        b axis round pivot (default its centre)."""
        v, f = box_mesh((0.0, 0.0, 0.0), size)
        centre = np.asarray(centre, float)
        pivot = centre if pivot is None else np.asarray(pivot, float)
        cp, sp, cy, sy = np.cos(pitch), np.sin(pitch), np.cos(yaw), np.sin(yaw)
        Rp = np.array([[cp, -sp, 0], [sp, cp, 0], [0, 0, 1.0]])          # about b: swings along a
        Ry = np.array([[cy, 0, sy], [0, 1, 0], [-sy, 0, cy]])
        local = (v + centre - pivot) @ Rp.T + pivot - centre
        return self.world(local @ Ry.T + centre), f

    def wall(self, a0: float, a1: float, b: float, height: float = 2.5) -> Mesh:
        """A wall facing the camera at distance b behind the path, from a0 to a1 along it."""
        return panel_mesh(self.world([a0, 0, b]), (a1 - a0) * self.a, height * self.up, (10, 4))

    def side_wall(self, a: float, b0: float, b1: float, height: float = 2.5) -> Mesh:
        """A wall across the path at a, from b0 to b1 (with `wall`, a room corner)."""
        return panel_mesh(self.world([a, 0, b0]), (b1 - b0) * self.b, height * self.up, (6, 4))

    def fence(self, a0: float, a1: float, b: float, height: float = 0.9, spacing: float = 1.0) -> Mesh:
        """Posts (8 cm square) every `spacing` m and two rails (4 x 8 cm) between them."""
        parts = []
        posts = np.arange(a0, a1 + 1e-9, spacing)
        for x in posts:
            parts.append(self.box([x, height / 2, b], [0.08, height, 0.08]))
        for x0, x1 in zip(posts, posts[1:]):
            for y in (0.35 * height, 0.85 * height):
                parts.append(self.box([(x0 + x1) / 2, y, b], [x1 - x0 - 0.08, 0.08, 0.04]))
        return merge(parts)

    def chair(self, a: float, b: float, yaw: float = 0.3) -> Mesh:
        """A chair of boxes: four legs, a seat at 0.45 m and a backrest up to 0.9 m."""
        parts = []
        off = np.array([[-0.19, -0.19], [0.19, -0.19], [-0.19, 0.19], [0.19, 0.19]])
        c, s = np.cos(yaw), np.sin(yaw)
        rot = lambda da, db: (a + c * da + s * db, b - s * da + c * db)
        for da, db in off:
            x, z = rot(da, db)
            parts.append(self.box([x, 0.215, z], [0.04, 0.43, 0.04], yaw))
        parts.append(self.box([a, 0.45, b], [0.45, 0.05, 0.45], yaw))
        x, z = rot(0.0, 0.2)
        parts.append(self.box([x, 0.675, z], [0.45, 0.4, 0.05], yaw))
        return merge(parts)

    def person(self, a: float, b: float, phase: float, direction: float = 1.0) -> Mesh:
        """A 1.75 m person of boxes at (a, b) walking along +-a: legs and arms swing with `phase` (radians)."""
        sw = 0.45 * np.sin(phase)
        parts = [self.box([a, 1.2, b], [0.26, 0.6, 0.4]),                      # torso (thin along the walk)
                 self.box([a, 1.63, b], [0.2, 0.24, 0.18])]                     # head
        for side, s in ((-0.1, 1.0), (0.1, -1.0)):
            hip = np.array([a, 0.9, b + side])
            parts.append(self.box(hip - [0, 0.45, 0], [0.14, 0.9, 0.14], pitch=s * sw * direction, pivot=hip))
            sh = np.array([a, 1.45, b + 2.3 * side])
            parts.append(self.box(sh - [0, 0.32, 0], [0.09, 0.64, 0.09], pitch=-s * sw * direction, pivot=sh))
        return merge(parts)


@dataclass(frozen=True)
class SceneSpec:
    """One test scene: the dog (preset), its motion (seconds, m/s; `action` of motion.generate, a walk
    unless said), the camera (azimuth from the path's normal, elevation degrees, distance m) and which
    objects stand where."""
    name: str
    breed: str
    seconds: float
    speed: float
    elevation: float
    distance: float
    objects: tuple[str, ...]
    note: str = ""
    action: str = "walk"


SCENES = (
    SceneSpec("open", "great_dane", 3.0, 1.0, 20.0, 3.4, (), "a big dog on an empty floor (baseline)"),
    SceneSpec("corner", "labrador", 3.0, 0.9, 25.0, 3.0, ("wall", "side_wall"), "a room corner 1 m behind the dog"),
    SceneSpec("fence", "beagle", 3.0, 0.8, 15.0, 2.6, ("fence", "wall"), "a fence 0.6 m behind, a wall behind it"),
    SceneSpec("chair", "dachshund", 3.0, 0.6, 30.0, 2.4, ("chair", "box", "wall"),
              "a chair and a box on the floor next to the path"),
    SceneSpec("person", "german_shepherd", 3.0, 0.9, 20.0, 3.2, ("person", "wall"),
              "a person walking past, 0.7 m behind the dog, the other way"),
    SceneSpec("in_out", "chihuahua", 5.0, 0.7, 25.0, 1.5, ("box", "wall"),
              "a small dog walking into and out of view; a box stays"),
)
SCENE_NAMES = tuple(s.name for s in SCENES)


def scene_spec(name: str) -> SceneSpec:
    for s in SCENES:
        if s.name == name:
            return s
    raise KeyError(f"unknown scene '{name}'; one of {', '.join(SCENE_NAMES)}")


def scene_objects(spec: SceneSpec, fr: Frame, t: float, path_len: float) -> list[Mesh]:
    """The scene's object meshes at time t (seconds)."""
    half = max(path_len / 2 + 1.0, 2.5)
    out = []
    for o in spec.objects:
        if o == "wall":
            far = "fence" in spec.objects or "person" in spec.objects       # room for what stands between
            out.append(fr.wall(-half - 2, half + 2, 1.8 if far else 1.0))
        elif o == "side_wall":
            out.append(fr.side_wall(half * 0.8, -1.5, 1.0))
        elif o == "fence":
            out.append(fr.fence(-half, half, 0.6))
        elif o == "chair":
            out.append(fr.chair(0.3 * path_len, 0.5))
        elif o == "box":
            out.append(fr.box([-0.25 * path_len, 0.15, 0.45], [0.4, 0.3, 0.3], yaw=0.4))
        elif o == "person":
            speed = 1.3                                       # m/s, the other way, crossing mid-sequence
            a = half + 0.5 - speed * t * (2 * half + 1.0) / (speed * spec.seconds)
            out.append(fr.person(a, 0.7, 2 * np.pi * 0.9 * t, -1.0))
    return out


def scene_frame_and_camera(root_path: np.ndarray, spec: SceneSpec):
    """(T, 3) world root positions -> (the scene Frame, camera (R, t)): the camera looks at the path's
    middle from the side (b points away from it), at the spec's elevation and distance."""
    start, end = root_path[0], root_path[-1]
    a = np.array([end[0] - start[0], 0.0, end[2] - start[2]])
    a = a / np.linalg.norm(a) if np.linalg.norm(a) > 1e-6 else np.array([0.0, 0.0, 1.0])
    b = np.cross(np.array([0.0, 1.0, 0.0]), a)           # the dog's right: away from a camera on its left
    mid = root_path.mean(0)
    fr = Frame(np.array([mid[0], 0.0, mid[2]]), a, b)
    e = np.radians(spec.elevation)
    target = np.array([mid[0], 0.6 * mid[1], mid[2]])
    eye = target - spec.distance * np.cos(e) * b + np.array([0.0, spec.distance * np.sin(e), 0.0])
    return fr, look_at(eye, target)


def render_clutter(spec: SceneSpec | str, frames: int | None = None, noise: bool = True, seed: int = 0,
                   cam: Intrinsics = KINECT_V2, static_dog: bool = False):
    """Render a scene: a moving dog (motion.generate at 15 fps; static_dog: its neutral pose slid along
    the path, fast, for tests) among the spec's objects -> dict(depth (F, H, W) metres, masks (F, H, W)
    bool: the visible dog, joints (F, 43, 3) camera frame or None, cam, R, t, spec). frames: use this
    many, evenly spread (default all)."""
    from ..body.dog import make_dog
    from ..body.kinematics import forward_kinematics, linear_blend_skinning
    from ..body.params import preset
    spec = scene_spec(spec) if isinstance(spec, str) else spec
    dog = make_dog(preset(spec.breed))
    fps = 15.0
    n_all = int(round(spec.seconds * fps))
    if static_dog:
        verts0, root0 = dog.neutral_vertices, dog.neutral_joints[0]
        fwd = np.array([0.0, 0.0, 1.0])
        roots = root0 + np.outer(np.linspace(0, spec.speed * spec.seconds, n_all), fwd)
        joints = None
    else:
        from ..motion.generate import ActionSpec, generate
        motion, _ = generate(dog, ActionSpec(spec.action, spec.seconds, spec.speed, 0.0, seed, fps))
        n_all = motion.num_frames
        roots = motion.root_pos
        J, T = forward_kinematics(motion.offsets, motion.quats, motion.root_pos, motion.translations)
        joints = J
    idx = np.arange(n_all) if frames is None else np.unique(np.linspace(0, n_all - 1, frames).round().astype(int))
    fr, (R, t) = scene_frame_and_camera(roots, spec)
    path_len = float(np.linalg.norm(roots[-1] - roots[0]))
    depths, masks, jc = [], [], []
    for k in idx:
        if static_dog:
            verts = verts0 + (roots[k] - root0)
        else:
            verts = linear_blend_skinning(dog.vertices_common, dog.weights, T[k:k + 1], dog.rest_joints)[0]
            jc.append(joints[k] @ R.T + t)
        extra = scene_objects(spec, fr, k / fps, path_len)
        depth, mask = render_depth(verts, dog.faces, cam, R, t, extra=extra)
        if noise:
            depth = apply_kinect_v2(depth, cam.fx, cam.fy, cam.cx, cam.cy, np.random.default_rng([seed, int(k)]))
        depths.append(depth)
        masks.append(mask)
    return dict(depth=np.array(depths), masks=np.array(masks), joints=np.array(jc) if jc else None, cam=cam,
                R=R, t=t, spec=spec, frames=idx)
