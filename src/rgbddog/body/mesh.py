"""Procedural dog mesh with one topology for every dog, and its skinning weights.

The body is an implicit surface: a smooth union of ~40 tapered, elliptical
capsules ("primitives") hung on the neutral skeleton (trunk, neck, skull,
muzzle, ears, leg segments, paws, tail segments). One reference dog is
meshed once with marching cubes; that mesh is the shared template. A new dog
gets the template's vertices carried over primitive by primitive (each vertex
keeps its position along and across the capsules it belongs to) and then
projected onto the new dog's surface. So every dog has the same vertex count
and faces, as the paper's "common topology", and the mesh is closed because
the template is. Skinning weights come from how close a vertex is to each
primitive; each primitive belongs to the joint that moves it.

Units: metres, body frame x left, y up, z forward (see `rgbddog.body.skeleton`).
"""
from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np

from ..shipped import TEMPLATE_MESH, asset_path
from .params import DogParams, check_anatomy
from .skeleton import JOINT_INDEX as J, NUM_JOINTS
from .stance import neutral_joints

MAX_INFLUENCES = 4


@dataclass(frozen=True)
class Primitives:
    """P tapered elliptical capsules. Shapes: (P, 3) points, (P, 2) radii (side, up)."""
    start: np.ndarray
    end: np.ndarray
    radii_start: np.ndarray
    radii_end: np.ndarray
    side_ref: np.ndarray       # (P, 3) the direction the "side" radius points to
    joint: np.ndarray          # (P,) joint whose transform moves the primitive
    blend: float               # smooth-union radius, metres


def vertex_normals(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """(V, 3) vertices and (F, 3) faces (counter-clockwise seen from outside) -> (V, 3) unit normals, each
    the area-weighted mean of its faces' (a vertex on no face: 0). Plain numpy, no `trimesh.Trimesh`: a
    Trimesh holds reference cycles, so the mesh fit's one per frame and round waited for the cyclic
    garbage collector and the heap grew with the recording's length (docs/benchmarks.md); 7x faster too."""
    v = np.asarray(vertices, np.float64)
    face_n = np.cross(v[faces[:, 1]] - v[faces[:, 0]], v[faces[:, 2]] - v[faces[:, 0]])   # 2 x area
    n = np.zeros_like(v)
    for k in range(3):
        np.add.at(n, faces[:, k], face_n)
    length = np.linalg.norm(n, axis=1, keepdims=True)
    return np.divide(n, length, out=np.zeros_like(n), where=length > 0)


def body_primitives(p: DogParams, X: np.ndarray | None = None, ear_thickness: float = 0.1, anatomy: int = 1,
                    trunk_length: float | None = None) -> Primitives:
    """Capsules of a dog in its neutral stance; the list is the same for every dog.

    ear_thickness: ear flap half-thickness / ear length (the template uses fat
    ears so that marching cubes resolves them; real dogs get thin ones).
    anatomy: 1 or 2 (docs/anatomy.md: the first neck capsule along the neck, cranium ending at the stop,
    muzzle from the stop to the nose joint). trunk_length: as `stance.neutral_joints`, metres.
    """
    v2 = check_anatomy(anatomy) == 2
    X = neutral_joints(p, anatomy, trunk_length) if X is None else X
    H = p.withers_height
    L = p.body_length_ratio * H if trunk_length is None else trunk_length
    elbow_h = p.leg_length_ratio * H
    chest_depth = H - elbow_h
    chest_w = p.chest_width_ratio * H
    leg_r = 0.5 * p.leg_thickness_ratio * H
    bulk = p.bulk
    rows = []
    x_ref, z_ref = np.array([1.0, 0, 0]), np.array([0, 0, 1.0])

    def add(joint, a, b, ra, rb, ref=x_ref):
        rows.append((np.asarray(a, float), np.asarray(b, float), np.asarray(ra, float), np.asarray(rb, float), ref, J[joint]))

    # the topline follows the spine (so a skeleton given from outside still gets its trunk)
    top = X[J["spine02"], 1] + 0.1 * chest_depth - 0.02 * H
    half_w = 0.5 * chest_w * bulk
    chest_cy = top - 0.5 * chest_depth
    chest_rw = 0.5 * chest_depth * (0.9 + 0.1 * bulk)
    z_s1, z_s2 = X[J["spine01"], 2], X[J["spine02"], 2]
    z_front = X[J["lArm"], 2] + 0.04 * L
    # trunk: fore chest, rib cage, loin and belly (tucked up), hindquarters
    if v2:
        # the fore chest's front end higher and smaller: the lower chest line rises from the brisket to the
        # prosternum in front of the points of shoulder, instead of version 1's round ball below and in front
        # of them, which the shorter version-2 trunk and the slimmer upper arm left standing out (G8)
        add("spine02", [0, chest_cy + 0.05 * chest_depth, z_s2 - 0.05 * L], [0, chest_cy + 0.15 * chest_depth, z_front],
            [0.95 * half_w, chest_rw], [0.65 * half_w, 0.6 * chest_rw])
    else:
        add("spine02", [0, chest_cy + 0.05 * chest_depth, z_s2 - 0.05 * L], [0, chest_cy + 0.08 * chest_depth, z_front],
            [0.95 * half_w, chest_rw], [0.7 * half_w, 0.75 * chest_rw])
    add("spine01", [0, chest_cy, z_s1], [0, chest_cy, z_s2], [half_w, chest_rw], [0.97 * half_w, chest_rw])
    belly_bottom = (top - 2 * chest_rw) + p.belly_tuck * 0.55 * chest_depth + 0.1 * chest_depth
    loin_rw = 0.5 * (top - belly_bottom)
    add("root", [0, top - loin_rw, 0.05 * L], [0, chest_cy, z_s1], [0.8 * half_w, loin_rw], [half_w, chest_rw])
    croup_rw = max(loin_rw, 0.28 * chest_depth * bulk)
    add("root", [0, top - 0.9 * croup_rw, -0.07 * L], [0, top - croup_rw, 0.06 * L],
        [0.85 * half_w, 0.9 * croup_rw], [0.8 * half_w, croup_rw])

    # neck: from the withers to the skull base, thinner towards the head
    neck_r = 0.42 * p.neck_thickness_ratio * H
    chain = ("spine02", "neck01", "neck02", "neck03", "neck04", "head")
    for k in range(5):
        a, b = X[J[chain[k]]], X[J[chain[k + 1]]]
        if k == 0 and v2:
            a = b - 0.5 * (X[J["neck02"]] - b)     # in line with the neck, not rising steeply out of the chest
        elif k == 0:
            a = a + np.array([0, -0.1 * chest_depth, 0.02 * L])
        r0 = neck_r * (1.15 - 0.08 * k) * np.sqrt(bulk)
        r1 = neck_r * (1.15 - 0.08 * (k + 1)) * np.sqrt(bulk)
        add(chain[k] if k else "spine02", a, b, [0.85 * r0, r0], [0.85 * r1, r1])

    # head: cranium and muzzle along the skull axis
    skull = p.skull_length_ratio * H
    head_w = p.head_width_ratio * skull
    head, nose = X[J["head"]], X[J["nose"]]
    axis = (nose - head) / np.linalg.norm(nose - head)
    up = np.cross(axis, x_ref)
    up /= np.linalg.norm(up)
    cr = 0.6 * head_w
    mw = 0.55 * p.muzzle_width_ratio * head_w
    if v2:
        # the muzzle: its top a stop depth below the cranium's front top ((0.25 + 0.85) cr), 0.15 cr for the
        # longest muzzles (muzzle_ratio 1.1: sighthounds' "scarcely perceptible stop") to 0.45 cr for the
        # shortest (0.15: brachycephalic), deeper where the nose joint would leave the muzzle (its centre at
        # most 0.5 mw above the head axis); the top parallel to the axis (the up radius tapers 1 -> 0.8 mw);
        # from the stop to 0.3 mw past the nose joint (the nose joint inside the nose leather, as in version 1)
        depth = 0.15 + 0.30 * min(max((1.1 - p.muzzle_ratio) / 0.95, 0.0), 1.0)
        up_stop = min((1.1 - depth) * cr - mw, 0.3 * mw)
        up_tip = up_stop + 0.2 * mw
        t_end = float(np.linalg.norm(nose - head)) + 0.3 * mw - 0.825 * mw   # end cap radius 0.825 mw
        # the cranium ends where its round front (up radius 0.85 cr, cap radius 0.875 cr) comes down to the
        # muzzle's top: there the profile has its crease, the stop. The smooth union rounds the crease and
        # moves its curvature peak forward (measured: CFR 0.87-0.92 x muzzle_ratio on the mesocephalic
        # presets when the capsules met at the stop), so they meet 6 % of the skull behind it
        t_crease = 0.94 * skull
        t_stop = min(t_crease, t_end - 0.2 * mw)   # a short muzzle: a ball reaching past the nose joint
        if t_crease <= t_end:
            f = (t_crease - t_stop) / max(t_end - t_stop, 1e-9)
            h_muzzle = up_stop + f * (up_tip - up_stop) + (1.0 - 0.2 * f) * mw
        else:
            h_muzzle = up_tip + 0.8 * mw * np.sqrt(max(1.0 - ((t_crease - t_end) / (0.825 * mw)) ** 2, 0.0))
        rise = min(max((h_muzzle - 0.25 * cr) / (0.85 * cr), 0.0), 1.0)
        t_cranium = max(t_crease - 0.875 * cr * np.sqrt(1.0 - rise ** 2), 0.3 * skull)
        # the cranium keeps version 1's taper and slope per unit length (radii 1 -> 0.9, 0.85 cr and the axis
        # 0.05 cr down over 0.55 skull): a short cranium (pug, bulldog) tapering as much over its short length
        # had a corner at its front end, on top of the head, that the stop finder took for the stop (bulldog
        # CFR 1.7 on the capsule surface; the mesh measured 0.31 only at the flat face patch's fold, G8)
        f_len = (t_cranium - 0.2 * skull) / (0.55 * skull)
        add("head", head + 0.2 * skull * axis + 0.3 * cr * up,
            head + t_cranium * axis + (0.3 - 0.05 * f_len) * cr * up,
            [cr, cr], [(1.0 - 0.1 * f_len) * cr, (1.0 - 0.15 * f_len) * cr])
        add("head", head + t_stop * axis + up_stop * up, head + t_end * axis + up_tip * up,
            [mw, 1.0 * mw], [0.85 * mw, 0.8 * mw])
    else:
        add("head", head + 0.2 * skull * axis + 0.3 * cr * up, head + 0.75 * skull * axis + 0.25 * cr * up,
            [cr, cr], [0.9 * cr, 0.85 * cr])
        add("head", head + 0.8 * skull * axis - 0.05 * cr * up, nose - 0.5 * mw * axis,
            [mw, 1.0 * mw], [0.85 * mw, 0.8 * mw])

    # ears: thin flaps
    for s in ("l", "r"):
        base, tip = X[J[f"{s}EarInner"]], X[J[f"{s}EarOuter"]]
        ear_len = np.linalg.norm(tip - base)
        add(f"{s}EarInner", base, tip, [0.32 * ear_len, ear_thickness * ear_len], [0.12 * ear_len, 0.7 * ear_thickness * ear_len], z_ref)

    # legs
    for s in ("l", "r"):
        jt = lambda n: X[J[f"{s}{n}"]]
        if v2:
            # version 2's humerus is longer and laid back under the chest: version 1's radii made the upper arm
            # a ball under the point of shoulder; the arm lies flat on the chest (G8)
            add(f"{s}Shoulder", jt("Shoulder"), jt("Arm"), [1.1 * leg_r, 1.4 * leg_r], [1.25 * leg_r, 1.45 * leg_r])
            add(f"{s}Arm", jt("Arm"), jt("Forearm"), [1.2 * leg_r, 1.45 * leg_r], [1.05 * leg_r, 1.2 * leg_r])
        else:
            add(f"{s}Shoulder", jt("Shoulder"), jt("Arm"), [1.2 * leg_r, 1.6 * leg_r], [1.5 * leg_r, 1.7 * leg_r])
            add(f"{s}Arm", jt("Arm"), jt("Forearm"), [1.5 * leg_r, 1.8 * leg_r], [1.1 * leg_r, 1.3 * leg_r])
        add(f"{s}Forearm", jt("Forearm"), jt("Wrist"), [1.05 * leg_r, 1.15 * leg_r], [0.8 * leg_r, 0.8 * leg_r])
        add(f"{s}Wrist", jt("Wrist"), jt("Hand"), [0.8 * leg_r, 0.75 * leg_r], [0.85 * leg_r, 0.8 * leg_r])
        paw_len = p.paw_size_ratio * H
        add(f"{s}Hand", jt("Hand") - 0.1 * (jt("Finger") - jt("Hand")), jt("Finger"),
            [max(0.9 * leg_r, 0.3 * paw_len), 0.32 * paw_len], [max(0.7 * leg_r, 0.22 * paw_len), 0.2 * paw_len])
        thigh_r = min(2.1 * leg_r * (0.8 + 0.2 * bulk), 0.25 * chest_depth)
        if v2:
            # the thigh a wedge, broad at the hip (from just in front of the hip joint back to the point of
            # buttock) and narrowing to the stifle, which shows at the front of its lower end; the second thigh
            # (gaskin) behind the top of the tibia, tapering to the hock (G8; version 1's round thigh hid the
            # stifle, and its 1.6 thigh radii fore and aft made it a ball on the shorter version-2 trunk)
            back = np.array([0.0, 0.0, -1.0])
            top_r = 0.9 * thigh_r
            add(f"{s}Leg", jt("Leg") + 0.3 * top_r * back, jt("LowerLeg") + 0.3 * leg_r * back,
                [0.75 * thigh_r, top_r], [1.0 * leg_r, 1.3 * leg_r])
            add(f"{s}LowerLeg", jt("LowerLeg") + 0.8 * leg_r * back + 0.1 * (jt("Ankle") - jt("LowerLeg")),
                jt("Ankle"), [0.9 * leg_r, 1.5 * leg_r], [0.6 * leg_r, 0.65 * leg_r])
        else:
            add(f"{s}Leg", jt("Leg"), jt("LowerLeg"), [thigh_r, 1.6 * thigh_r], [0.6 * thigh_r, 0.85 * thigh_r])
            add(f"{s}LowerLeg", jt("LowerLeg"), jt("Ankle"), [0.65 * thigh_r, 0.9 * thigh_r], [0.6 * leg_r, 0.65 * leg_r])
        add(f"{s}Ankle", jt("Ankle"), jt("Foot"), [0.6 * leg_r, 0.62 * leg_r], [0.75 * leg_r, 0.7 * leg_r])
        add(f"{s}Foot", jt("Foot") - 0.1 * (jt("Toe") - jt("Foot")), jt("Toe"),
            [max(0.85 * leg_r, 0.28 * paw_len), 0.3 * paw_len], [max(0.65 * leg_r, 0.2 * paw_len), 0.18 * paw_len])

    # tail: tapering segments
    tail_r = 0.5 * p.tail_thickness_ratio * H
    names = ("tailBase", "tail1", "tail2", "tail3", "tail4", "tail5", "tail6", "tailEnd")
    for k in range(7):
        r0 = tail_r * (1.0 - 0.1 * k)
        r1 = tail_r * (1.0 - 0.1 * (k + 1))
        add(names[k], X[J[names[k]]], X[J[names[k + 1]]], [r0, r0], [r1, r1])

    start, end, ra, rb, ref, joint = (np.array(c) for c in zip(*rows))
    return Primitives(start, end, ra, rb, ref, joint.astype(np.int64), blend=0.012 * H)


def _frames(prims: Primitives):
    """Per primitive: axis unit vector, length, side and up unit vectors."""
    axis = prims.end - prims.start
    length = np.linalg.norm(axis, axis=1)
    axis = axis / np.maximum(length, 1e-9)[:, None]
    side = prims.side_ref - np.sum(prims.side_ref * axis, 1, keepdims=True) * axis
    side /= np.linalg.norm(side, axis=1, keepdims=True)
    up = np.cross(axis, side)
    return axis, length, side, up


def local_coords(points: np.ndarray, prims: Primitives):
    """Points (N, 3) in each primitive's frame.

    Returns t (N, P) position along the axis (0 at start, 1 at end, unclamped),
    and the side / up coordinates divided by the local radii, (N, P) each.
    """
    axis, length, side, up = _frames(prims)
    d = points[:, None, :] - prims.start[None]
    t = np.einsum("npk,pk->np", d, axis) / np.maximum(length, 1e-9)
    tc = np.clip(t, 0.0, 1.0)
    r = prims.radii_start[None] + tc[..., None] * (prims.radii_end - prims.radii_start)[None]
    return t, np.einsum("npk,pk->np", d, side) / r[..., 0], np.einsum("npk,pk->np", d, up) / r[..., 1]


def primitive_fields(points: np.ndarray, prims: Primitives) -> np.ndarray:
    """Approximate signed distance (N, P) of points to each capsule, metres (<0 inside)."""
    _, length, _, _ = _frames(prims)
    t, ls, lu = local_coords(points, prims)
    tc = np.clip(t, 0.0, 1.0)
    r = prims.radii_start[None] + tc[..., None] * (prims.radii_end - prims.radii_start)[None]
    r_cap = r.mean(-1)
    la = (t - tc) * length / r_cap          # beyond the ends: round caps
    q = np.sqrt(ls ** 2 + lu ** 2 + la ** 2)
    return (q - 1.0) * r.min(-1)


def body_field(points: np.ndarray, prims: Primitives, chunk: int = 100_000) -> np.ndarray:
    """Smooth union (log-sum-exp) of all capsules: (N,) approximate signed distance."""
    out = np.empty(len(points))
    k = prims.blend
    for i in range(0, len(points), chunk):
        f = primitive_fields(points[i:i + chunk], prims)
        m = f.min(1)
        out[i:i + chunk] = m - k * np.log(np.exp(-(f - m[:, None]) / k).sum(1))
    return out


def _soft_assign(f: np.ndarray, tau: float, keep: int) -> np.ndarray:
    """Softmax of -f / tau over primitives, keeping the `keep` largest per row."""
    z = -(f - f.min(1, keepdims=True)) / tau
    w = np.exp(z)
    if keep < w.shape[1]:
        idx = np.argpartition(-w, keep, axis=1)[:, keep:]
        np.put_along_axis(w, idx, 0.0, axis=1)
    return w / w.sum(1, keepdims=True)


def skinning_weights(vertices: np.ndarray, prims: Primitives, height: float) -> np.ndarray:
    """(V, 43) weights, at most 4 joints per vertex, rows summing to 1."""
    f = primitive_fields(vertices, prims)
    w_prim = _soft_assign(f, 0.025 * height, keep=f.shape[1])
    w = np.zeros((len(vertices), NUM_JOINTS))
    np.add.at(w.T, prims.joint, w_prim.T)
    return limit_influences(w)


def limit_influences(w: np.ndarray, keep: int = MAX_INFLUENCES) -> np.ndarray:
    """Keep each vertex's `keep` largest weights (dropping those under 1e-3); rows sum to 1."""
    w = np.array(w, dtype=np.float64)
    idx = np.argpartition(-w, keep, axis=1)[:, keep:]
    np.put_along_axis(w, idx, 0.0, axis=1)
    w[w < 1e-3] = 0.0
    return w / w.sum(1, keepdims=True)


@dataclass(frozen=True)
class Template:
    """The shared mesh: faces, and each vertex's place relative to the capsules."""
    faces: np.ndarray          # (F, 3) int
    vertices: np.ndarray       # (V, 3) the reference dog's neutral mesh
    t: np.ndarray              # (V, P) coordinates in each primitive (see local_coords)
    side: np.ndarray
    up: np.ndarray
    assign: np.ndarray         # (V, P) how much each primitive carries the vertex


TEMPLATE_SPACING = 0.0175     # marching-cubes voxel (m) on the reference dog: ~5k vertices


TEMPLATE_ASSET = asset_path(TEMPLATE_MESH)


def reference_primitives() -> Primitives:
    """Capsules of the reference dog that the template is meshed from (fat ears and tail)."""
    ref = DogParams("template", ear_size_ratio=1.2, tail_thickness_ratio=0.1).validate()
    return body_primitives(ref, ear_thickness=0.22)


def build_template_mesh(spacing: float = TEMPLATE_SPACING) -> tuple[np.ndarray, np.ndarray]:
    """Marching cubes on the reference dog -> (vertices (V, 3), faces (F, 3)), one closed surface."""
    from skimage.measure import marching_cubes
    import trimesh

    prims = reference_primitives()
    r = np.maximum(prims.radii_start, prims.radii_end).max(1)
    lo = np.minimum(prims.start, prims.end).min(0) - r.max() - 0.03
    hi = np.maximum(prims.start, prims.end).max(0) + r.max() + 0.03
    axes = [lo[i] + spacing * np.arange(int(np.ceil((hi[i] - lo[i]) / spacing)) + 1) for i in range(3)]
    grid = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 3)
    vol = body_field(grid, prims).reshape(len(axes[0]), len(axes[1]), len(axes[2]))
    verts, faces, _, _ = marching_cubes(vol, level=0.0, spacing=(spacing,) * 3)
    mesh = trimesh.Trimesh(verts + lo, faces[:, ::-1], process=True)   # merges duplicate vertices
    mesh = max(mesh.split(only_watertight=False), key=lambda m: len(m.vertices))
    mesh.remove_unreferenced_vertices()
    if mesh.volume < 0:
        mesh.invert()
    return _project(np.asarray(mesh.vertices), prims), np.asarray(mesh.faces, dtype=np.int64)


@functools.lru_cache(maxsize=1)
def template() -> Template:
    """The shared mesh. Read from the packaged asset so that every machine has the
    same topology (`scripts/build_template.py` rebuilds it); built if missing."""
    prims = reference_primitives()
    if TEMPLATE_ASSET.exists():
        with np.load(TEMPLATE_ASSET, allow_pickle=False) as d:
            verts, faces = d["vertices"].astype(np.float64), d["faces"].astype(np.int64)
    else:
        verts, faces = build_template_mesh()
    t, side, up = local_coords(verts, prims)
    assign = _soft_assign(primitive_fields(verts, prims), 0.35 * prims.blend, keep=4)
    return Template(faces, verts, t, side, up, assign)


def _project(points: np.ndarray, prims: Primitives, iterations: int = 12, tol: float = 1e-5) -> np.ndarray:
    """Newton steps onto the zero level of `body_field` (gradient by central differences)."""
    eps = 0.05 * prims.blend
    offsets = np.vstack([np.eye(3), -np.eye(3)]) * eps
    for _ in range(iterations):
        f = body_field(points, prims)
        if np.abs(f).max() < tol:
            break
        fs = body_field((points[:, None, :] + offsets[None]).reshape(-1, 3), prims).reshape(-1, 6)
        grad = (fs[:, :3] - fs[:, 3:]) / (2 * eps)
        g2 = np.maximum((grad ** 2).sum(1, keepdims=True), 1e-6)
        step = f[:, None] * grad / g2
        # bounded steps keep thin parts (ears, tail tip) from jumping across
        norm = np.linalg.norm(step, axis=1, keepdims=True)
        step *= np.minimum(1.0, 2 * prims.blend / np.maximum(norm, 1e-12))
        points = points - step
    return points


def _cap_radius(prims: Primitives, tc: np.ndarray) -> np.ndarray:
    """(V, P) the round-cap radius (`primitive_fields`) at clipped axis positions tc (V, P)."""
    r = prims.radii_start[None] + tc[..., None] * (prims.radii_end - prims.radii_start)[None]
    return r.mean(-1)


def transfer_template(prims: Primitives, tpl: Template | None = None, anatomy: int = 1) -> np.ndarray:
    """The shared template's vertices placed on another dog's capsules: (V, 3).

    anatomy 1: a vertex's place along a capsule scales with the capsule's length, on its round caps too;
    anatomy 2: on the caps it scales with the cap's radius (a short, thick capsule such as a brachycephalic
    muzzle keeps its round front instead of the template's vertices bunching inside it)."""
    tpl = template() if tpl is None else tpl
    axis, length, side, up = _frames(prims)
    tc = np.clip(tpl.t, 0.0, 1.0)
    r = prims.radii_start[None] + tc[..., None] * (prims.radii_end - prims.radii_start)[None]
    along = tpl.t * length
    side_n, up_n = tpl.side, tpl.up
    if check_anatomy(anatomy) == 2:
        ref = reference_primitives()
        _, ref_length, _, _ = _frames(ref)
        beyond = (tpl.t - tc) * ref_length / _cap_radius(ref, tc)     # past the ends, in cap radii
        along = tc * length + beyond * _cap_radius(prims, tc)
        along, side_n, up_n, r = _muzzle_front_v2(prims, ref, tpl, length, ref_length, along, r)
    cand = (prims.start[None] + along[..., None] * axis[None]
            + (side_n * r[..., 0])[..., None] * side[None] + (up_n * r[..., 1])[..., None] * up[None])
    verts = np.einsum("vp,vpk->vk", tpl.assign, cand)
    return _project(verts, prims)


#: anatomy 2: the muzzle's index in `body_primitives` (4 trunk, 5 neck, the cranium, then the muzzle)
MUZZLE = 10
#: anatomy 2: where along the template's muzzle the redistribution of `_muzzle_front_v2` starts (its length)
MUZZLE_FRONT_FROM = 0.25


def _muzzle_front_v2(prims: Primitives, ref: Primitives, tpl: Template, length, ref_length, along, r):
    """Anatomy 2, the muzzle column of `transfer_template`: (along (V, P), side (V, P), up (V, P), r (V, P, 2))
    with the template's muzzle vertices from MUZZLE_FRONT_FROM of its length to the nose's pole spread over
    the same stretch of this dog's muzzle in proportion to the meridian's arc length (the straight side, then
    the quarter circle of the round front). The template's muzzle is a mesocephalic one (4.2 cap radii long):
    a brachycephalic muzzle (pug, bulldog: 0.3) is nearly all round front, which the template's 14 cap
    vertices drew as a flat patch; its straight side's rings now go round the front instead. Only where this
    dog's muzzle is shorter, in cap radii, than the template's (otherwise as before)."""
    m = MUZZLE
    R, R_ref = float(prims.radii_end[m].mean()), float(ref.radii_end[m].mean())
    L, L_ref = float(length[m]), float(ref_length[m])
    side_n, up_n = tpl.side.copy(), tpl.up.copy()
    if L / R >= L_ref / R_ref:
        return along, side_n, up_n, r
    t = tpl.t[:, m]
    rho = np.hypot(tpl.side[:, m], tpl.up[:, m])
    la = np.maximum(t - 1.0, 0.0) * L_ref / R_ref                 # past the front end, in cap radii
    s_ref = np.where(t <= 1.0, t * L_ref, L_ref + R_ref * np.arctan2(la, rho))
    t0 = MUZZLE_FRONT_FROM
    u = (s_ref - t0 * L_ref) / ((1 - t0) * L_ref + 0.5 * np.pi * R_ref)
    front = u > 0                                                  # the stretch that is redistributed
    s_new = t0 * L + u * ((1 - t0) * L + 0.5 * np.pi * R)
    q = np.hypot(rho, la)                                          # the vertex's distance in radii (~1)
    phi = np.clip((s_new - L) / R, 0.0, 0.5 * np.pi)               # 0 on the straight side
    direction = np.stack([tpl.side[:, m], tpl.up[:, m]], -1) / np.maximum(rho, 1e-9)[:, None]
    radial = np.where(s_new <= L, rho, q * np.cos(phi))
    new_along = np.where(s_new <= L, s_new, L + q * np.sin(phi) * R)
    along, r = along.copy(), r.copy()
    along[front, m] = new_along[front]
    side_n[front, m] = radial[front] * direction[front, 0]
    up_n[front, m] = radial[front] * direction[front, 1]
    tc = np.clip(new_along / max(L, 1e-9), 0.0, 1.0)
    r[front, m] = prims.radii_start[m] + tc[front, None] * (prims.radii_end[m] - prims.radii_start[m])
    return along, side_n, up_n, r
