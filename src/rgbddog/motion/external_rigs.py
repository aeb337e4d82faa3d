"""Our 43 joints on rigged, animated dogs made by other people (the Quaternius glTF files), and a
similarity transform that puts such a dog in our body frame.

Rigs (`detect_rig`, from the bone names):
- "uaap": Ultimate Animated Animal Pack (Husky, ShibaInu, Wolf, Fox): one rig, its tail 3 to 8 bones;
- "farm2018": Farm Animals Animated (the Pug);
- "pack2017": Animal Pack Vol. 2 (Wolf, Cat): bones named Bone, Bone.001 .. Bone.019.

How a joint is found (`RIG_TABLES`; measured in the file's rest pose, then fixed, so a mapped joint
rides rigidly on the rig's bones in every pose):
- a node name: that node's origin (in Blender's words, the bone's head);
- `Along(points, u)`: the point at fraction u of the arc length of the polyline through `points`
  (node names, `Tip`s, or one `Chain`); it stays at the same fraction of the segment it falls in;
- `Tip(bones)`: a vertex landmark: of the vertices with at least half their skin weight on `bones`,
  the mean of those furthest forward along the dog's heading (within 5% of the part's length of the
  front); the same vertices, skinned, in every pose (nose, toe tips);
- `Centreline(bones, u)`: on the mesh part skinned to `bones` (a tail), the centre of the ring of
  surface points at distance u * (the part's length) from where the part joins the body, distances
  measured over the welded rest mesh; u = 1: the part's farthest vertex. It follows the tail's
  flesh where the bones do not (the ShibaInu's curl is one rigid bone);
- `Chain(start)`: inside `Along` or `Centreline`, the node and its only-child descendants down to a leaf.
Joints without a counterpart in a rig are NaN (`shared_joints`); docs/external_meshes.md says why.

Frames: the files are glTF (y up, right handed, the artist's units: the UAAP dogs are about 2 units
at the withers). UAAP and the pug face +Z (their left = +X); the 2017 pack faces +X (left = -Z).
Our body frame (`rgbddog.body.skeleton`, also the motion modules' world frame): metres, x = the
dog's left, y = up, z = forward, ground at y = 0, the root above the origin. `body_frame_transform`
gives the (4, 4) similarity (rotation about y only, uniform scale, translation) taking the file's
frame to it for one asset, from its rest pose: heading = from the hips to the shoulders
(lLeg/rLeg -> lArm/rArm) made horizontal, scale = a given withers height over the mesh's.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..body.skeleton import JOINT_INDEX, JOINT_NAMES, NUM_JOINTS
from ..errors import InputError
from ..io.glb_skinned import SkinnedAsset, rest_nodes, skin_vertices


@dataclass(frozen=True)
class Tip:
    """Vertex landmark: the cap of the part on `bones` (vertices with >= half their weight there) that
    lies furthest forward at rest."""
    bones: tuple[str, ...]


@dataclass(frozen=True)
class Chain:
    """A node and its only-child descendants down to a leaf (a bone chain such as a tail)."""
    start: str


@dataclass(frozen=True)
class Along:
    """The point at fraction u (0..1) of the arc length of the polyline through `points` at rest."""
    points: tuple
    u: float


@dataclass(frozen=True)
class Centreline:
    """The axis of the mesh part on `bones` (names, or a `Chain`; e.g. a tail) at fraction u of its
    length: the centre of its surface points at distance u * length from where it joins the body
    (u = 1: its farthest vertex)."""
    bones: tuple[str, ...] | Chain
    u: float


#: our tail joints tailBase .. tailEnd as fractions of the tail's length (body.stance: 7 segments,
#: lengths falling linearly from 1.25 to 0.75 of the mean)
TAIL_FRACTIONS = tuple(float(u) for u in np.concatenate([[0.0], np.cumsum(np.linspace(1.25, 0.75, 7)) / 7.0]).round(4))
_TAIL_NAMES = ("tailBase", "tail1", "tail2", "tail3", "tail4", "tail5", "tail6", "tailEnd")


def _tail(bones) -> dict:
    return {n: Centreline(bones, u) for n, u in zip(_TAIL_NAMES, TAIL_FRACTIONS)}


def _neck(points, start: float) -> dict:
    """neck01..neck04 evenly along `points` (which end at the skull base) from fraction `start`."""
    return {f"neck0{k + 1}": Along(points, start + k * (1 - start) / 4) for k in range(4)}


def _uaap() -> dict:
    t = {"root": "Back", "spine01": "Torso2", "spine02": "Torso3", "head": "Head", "nose": Tip(("Head",)),
         **_neck(("Neck1", "Neck2", "Neck3", "Head"), 0.0), **_tail(Chain("Tail1"))}
    for s, S in (("l", "L"), ("r", "R")):
        t |= {f"{s}Arm": f"FrontUpperLeg.{S}", f"{s}Forearm": f"FrontLowerLeg.{S}",
              # the FK lower leg and the IK paw part when the leg over-reaches (gallop: ~0.1 withers); the
              # mesh bends between them
              f"{s}Wrist": Along((f"FrontLowerLeg.{S}_end", f"IKFrontLeg.{S}"), 0.5),
              f"{s}Hand": f"FF.{S}", f"{s}Finger": f"FF.{S}_end",
              f"{s}EarInner": f"Ear1.{S}", f"{s}EarOuter": f"Ear4.{S}_end",
              f"{s}Leg": f"BackLeg.{S}", f"{s}LowerLeg": f"BackUpperLeg.{S}", f"{s}Ankle": f"BackLowerLeg.{S}",
              f"{s}Foot": f"FFB.{S}", f"{s}Toe": f"FFB.{S}_end"}
    return t


def _farm2018() -> dict:
    # Shoulders -> Neck -> Head is the neck (the "Shoulders" bone starts at the withers)
    t = {"root": "Hips", "spine01": "Torso", "spine02": "Shoulders", "head": "Head", "nose": Tip(("Head",)),
         **_neck(("Shoulders", "Neck", "Head"), 0.2)}
    for s, S in (("l", "L"), ("r", "R")):
        # two-bone legs: the hind one bends backward (apex behind the hip-to-paw line), a hock
        t |= {f"{s}Arm": f"FrontUpLeg.{S}", f"{s}Forearm": f"FrontLowLeg.{S}", f"{s}Hand": f"FrontFoot.{S}",
              f"{s}Finger": Tip((f"FrontFoot.{S}",)),
              f"{s}Leg": f"BackUpLeg.{S}", f"{s}Ankle": f"BackLowLeg.{S}", f"{s}Foot": f"BackFoot.{S}",
              f"{s}Toe": Tip((f"BackFoot.{S}",))}
    return t


def _pack2017() -> dict:
    neck = ("Bone.002", "Bone.003")
    t = {"root": "Bone", "spine01": "Bone.001", "spine02": "Bone.002", "head": "Bone.003",
         "nose": Tip(("Bone.003",)), **_neck(neck, 0.2), **_tail(Chain("Bone.004"))}
    # (front shoulder, elbow, paw; hip, stifle, paw) per side; the hind leg's middle joint bends forward
    legs = {"l": ("Bone.017", "Bone.018", "Bone.019", "Bone.008", "Bone.009", "Bone.010"),
            "r": ("Bone.014", "Bone.015", "Bone.016", "Bone.011", "Bone.012", "Bone.013")}
    for s, (arm, fore, paw, hip, stifle, foot) in legs.items():
        t |= {f"{s}Arm": arm, f"{s}Forearm": fore, f"{s}Hand": paw, f"{s}Finger": Tip((paw,)),
              f"{s}Leg": hip, f"{s}LowerLeg": stifle, f"{s}Foot": foot, f"{s}Toe": Tip((foot,))}
    return t


#: rig -> {our joint name: how to find it}; joints not listed are not shared
RIG_TABLES: dict[str, dict] = {"uaap": _uaap(), "farm2018": _farm2018(), "pack2017": _pack2017()}
#: bones whose presence identifies each rig
_SIGNATURES = {
    "uaap": {"Body", "Back", "Torso3", "Neck1", "Head", "FrontUpperLeg.L", "BackLowerLeg.R", "FF.L", "FFB.R",
             "IKFrontLeg.L", "Tail1"},
    "farm2018": {"Hips", "Shoulders", "Neck", "Head", "FrontUpLeg.L", "BackLowLeg.R", "FrontFoot.L", "BackFoot.R"},
    "pack2017": {"Bone"} | {f"Bone.{k:03d}" for k in range(1, 20)},
}
assert all(set(t) <= set(JOINT_NAMES) for t in RIG_TABLES.values())


def detect_rig(asset: SkinnedAsset) -> str:
    """The rig's name from the asset's bone names; a rig we have no table for -> InputError."""
    names = set(asset.node_names)
    found = [r for r, sig in _SIGNATURES.items() if sig <= names]
    if len(found) != 1:
        bones = ", ".join(asset.joint_names()[:8])
        raise InputError(f"{asset.source}: unknown rig (bones {bones}, ...); known rigs: {', '.join(_SIGNATURES)}")
    return found[0]


def chain_names(asset: SkinnedAsset, node: int) -> list[str]:
    """The names of node `node` and its only-child descendants down to a leaf (what a `Chain` names)."""
    out = [asset.node_names[node]]
    while len(kids := np.nonzero(asset.node_parents == node)[0]) == 1:
        node = int(kids[0])
        out.append(asset.node_names[node])
    return out


def mostly_on(asset: SkinnedAsset, bones) -> np.ndarray:
    """(V,) bool: the vertices with at least half their skinning weight on the bones named `bones`."""
    slots = [k for k, n in enumerate(asset.skin_joints) if asset.node_names[n] in bones]
    return np.where(np.isin(asset.joints, slots), asset.weights, 0.0).sum(1) >= 0.5


def tail_bones(asset: SkinnedAsset, rig: str) -> tuple[str, ...]:
    """The names of the bones the rig's tail is skinned to (its `Chain` walked down the asset's nodes);
    () for a rig without a tail."""
    spec = _table(rig).get("tailEnd")
    if spec is None:
        return ()
    bones = spec.bones
    if not isinstance(bones, Chain):
        return tuple(bones)
    return tuple(chain_names(asset, list(asset.node_names).index(bones.start)))


def shared_joints(rig: str) -> np.ndarray:
    """(43,) bool: the joints the rig has a counterpart for."""
    table = _table(rig)
    return np.array([n in table for n in JOINT_NAMES])


def _table(rig: str) -> dict:
    if rig not in RIG_TABLES:
        raise InputError(f"unknown rig '{rig}'; known rigs: {', '.join(RIG_TABLES)}")
    return RIG_TABLES[rig]


@dataclass(frozen=True)
class RigPoints:
    """Our joints as fixed blends of an asset's points, resolved at rest.

    Point k is node k's origin for k < N, else the vertex `vertex[k - N]` skinned. Joint j is
    ``sum_k weight[j, k] * point[index[j, k]]`` (rows padded with weight 0); index, weight (43, K);
    shared (43,) bool; vertex (L,) the vertex ids the table uses."""
    vertex: np.ndarray
    index: np.ndarray
    weight: np.ndarray
    shared: np.ndarray


def _welded_edges(asset: SkinnedAsset) -> tuple[np.ndarray, np.ndarray]:
    """The rest mesh's edges between welded vertices: (E, 2) ids and (V,) id of each vertex. Low-poly,
    flat-shaded files split a vertex per face normal; welding coincident positions reconnects the surface."""
    v = asset.vertices
    tol = 1e-6 * max(float(np.ptp(v, axis=0).max()), 1e-12)
    _, weld = np.unique(np.round(v / tol).astype(np.int64), axis=0, return_inverse=True)
    weld = weld.reshape(-1)
    f = weld[asset.faces]
    e = np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]])
    return e[e[:, 0] != e[:, 1]], weld


class _Resolver:
    """Turns table entries into {point index: weight} over the asset's node origins (k < N) and
    vertices (N + vertex id), at rest."""

    def __init__(self, asset: SkinnedAsset, rig: str, table: dict):
        self.asset, self.rig = asset, rig
        self.N = len(asset.node_names)
        self.index = {n: i for i, n in enumerate(asset.node_names)}
        self.rest = rest_nodes(asset)[:, :3, 3]
        lf, rf = (self.rest[self._node(table[n])] for n in ("lArm", "rArm"))
        lh, rh = (self.rest[self._node(table[n])] for n in ("lLeg", "rLeg"))
        self.forward = heading(0.5 * (lf + rf) - 0.5 * (lh + rh))
        self._geodesic: dict = {}

    def _node(self, name: str) -> int:
        if name not in self.index:
            raise InputError(f"{self.asset.source}: rig '{self.rig}' needs a node '{name}', the file has none")
        return self.index[name]

    def _on_bones(self, bones: tuple[str, ...]) -> np.ndarray:
        """(V,) bool: vertices with at least half their weight on `bones`."""
        skin = {self.asset.node_names[n] for n in self.asset.skin_joints}
        if not set(bones) <= skin:
            raise InputError(f"{self.asset.source}: rig '{self.rig}': bones {bones} are not all skin joints")
        on = mostly_on(self.asset, bones)
        if not on.any():
            raise InputError(f"{self.asset.source}: rig '{self.rig}': no vertex is mostly on {bones}")
        return on

    def _tip(self, tip: Tip) -> dict[int, float]:
        cand = np.nonzero(self._on_bones(tip.bones))[0]
        score = self.asset.vertices[cand] @ self.forward
        # the mean of the cap within 5% of the part's extent from its extreme: the middle of a flat
        # low-poly nose or paw front, not one of its corners
        cap = cand[score >= score.max() - 0.05 * np.ptp(score)]
        return {self.N + int(k): 1.0 / len(cap) for k in cap}

    def _point(self, p) -> dict[int, float]:
        return self._tip(p) if isinstance(p, Tip) else {self._node(p): 1.0}

    def _position(self, point: dict[int, float]) -> np.ndarray:
        """Rest position of a blend of points."""
        return sum(w * (self.rest[k] if k < self.N else self.asset.vertices[k - self.N]) for k, w in point.items())

    def _polyline(self, points) -> list:
        out = []
        for p in points:
            if isinstance(p, Chain):
                out += chain_names(self.asset, self._node(p.start))
            else:
                out.append(p)
        return out

    def _along(self, spec: Along) -> dict[int, float]:
        pts = [self._point(p) for p in self._polyline(spec.points)]
        seg = np.linalg.norm(np.diff([self._position(p) for p in pts], axis=0), axis=1)
        if len(seg) == 0 or seg.sum() == 0:
            return pts[0]
        s = spec.u * seg.sum()
        i = min(int(np.searchsorted(np.cumsum(seg), s, side="left")), len(seg) - 1)
        u = float(np.clip((s - seg[:i].sum()) / seg[i], 0.0, 1.0)) if seg[i] > 0 else 0.0
        out: dict[int, float] = {}
        for point, w in ((pts[i], 1.0 - u), (pts[i + 1], u)):
            for k, wk in point.items():
                out[k] = out.get(k, 0.0) + w * wk
        return out

    def _part_distances(self, bones: tuple[str, ...] | Chain):
        """Surface distance over the rest mesh from where the part on `bones` joins the rest of the
        mesh (its seam; without one, from its point nearest the first bone's origin).
        Returns (d (W,) per welded point, inf off the part; the part's edges (E, 2) in welded ids;
        a vertex id for each welded id)."""
        if bones not in self._geodesic:
            from scipy.sparse import coo_matrix
            from scipy.sparse.csgraph import dijkstra
            names = bones
            if isinstance(bones, Chain):     # the chain's skin joints (leaf "_end" nodes carry no weight)
                skin = {self.asset.node_names[n] for n in self.asset.skin_joints}
                names = tuple(n for n in self._polyline((bones,)) if n in skin)
            on = self._on_bones(names)
            edges, weld = _welded_edges(self.asset)
            W = int(weld.max()) + 1
            part = np.zeros(W, bool)
            part[weld[on]] = True
            seam = np.unique(np.concatenate([edges[part[edges[:, 0]] & ~part[edges[:, 1]], 0],
                                             edges[part[edges[:, 1]] & ~part[edges[:, 0]], 1]]))
            if not len(seam):
                cand = np.nonzero(on)[0]
                near = np.linalg.norm(self.asset.vertices[cand] - self.rest[self._node(names[0])], axis=1)
                seam = weld[cand[[np.argmin(near)]]]
            inner = np.unique(np.sort(edges[part[edges[:, 0]] & part[edges[:, 1]]], axis=1), axis=0)
            vertex_of = np.zeros(W, np.int64)
            vertex_of[weld[::-1]] = np.arange(len(weld))[::-1]      # the first vertex of each welded point
            pos = self.asset.vertices[vertex_of]
            length = np.maximum(np.linalg.norm(pos[inner[:, 0]] - pos[inner[:, 1]], axis=1), 1e-12)
            graph = coo_matrix((length, (inner[:, 0], inner[:, 1])), shape=(W, W)).tocsr()
            d = dijkstra(graph, directed=False, indices=seam, min_only=True)
            self._geodesic[bones] = (np.where(part, d, np.inf), inner, vertex_of)
        return self._geodesic[bones]

    def _centreline(self, spec: "Centreline") -> dict[int, float]:
        d, edges, vertex_of = self._part_distances(spec.bones)
        ok = np.isfinite(d)
        length = d[ok].max()
        if spec.u >= 1.0 or length == 0:
            return {self.N + int(vertex_of[np.argmax(np.where(ok, d, -1.0))]): 1.0}
        if spec.u <= 0.0:
            ring = np.nonzero(d == 0)[0]
            return {self.N + int(vertex_of[k]): 1.0 / len(ring) for k in ring}
        # the mean of the points where the distance field crosses u * length on the part's edges: a
        # ring round the part, centred on its axis, however few vertices a low-poly tail has
        s = spec.u * length
        da, db = d[edges[:, 0]], d[edges[:, 1]]
        cross = np.isfinite(da) & np.isfinite(db) & (np.minimum(da, db) < s) & (np.maximum(da, db) >= s)
        t = (s - da[cross]) / (db[cross] - da[cross])
        out: dict[int, float] = {}
        for (ka, kb), tk in zip(edges[cross], t):
            for k, w in ((ka, 1.0 - tk), (kb, tk)):
                key = self.N + int(vertex_of[k])
                out[key] = out.get(key, 0.0) + w / len(t)
        return out

    def resolve(self, spec) -> dict[int, float]:
        if isinstance(spec, Along):
            return self._along(spec)
        if isinstance(spec, Centreline):
            return self._centreline(spec)
        return self._point(spec)


def rig_points(asset: SkinnedAsset, rig: str) -> RigPoints:
    """Resolve the rig's table on this asset (its node names, rest pose and vertices)."""
    table = _table(rig)
    res = _Resolver(asset, rig, table)
    blends = {JOINT_INDEX[name]: res.resolve(spec) for name, spec in table.items()}
    vertex = np.unique([k - res.N for b in blends.values() for k in b if k >= res.N]).astype(np.int64)
    remap = {res.N + int(v): res.N + i for i, v in enumerate(vertex)}
    K = max(len(b) for b in blends.values())
    index, weight = np.zeros((NUM_JOINTS, K), np.int64), np.zeros((NUM_JOINTS, K))
    for j, b in blends.items():
        index[j, :len(b)] = [remap.get(k, k) for k in b]
        weight[j, :len(b)] = list(b.values())
    return RigPoints(vertex, index, weight, shared_joints(rig))


def external_joints(asset: SkinnedAsset, rig: str, node_world: np.ndarray,
                    points: RigPoints | None = None) -> np.ndarray:
    """Our 43 joints on a posed asset: (..., N, 4, 4) node world matrices (`pose_nodes`) -> (..., 43, 3),
    in the file's frame and units, NaN rows for joints the rig does not share.
    points: `rig_points(asset, rig)`, to resolve the table once for many calls."""
    rp = rig_points(asset, rig) if points is None else points
    node_world = np.asarray(node_world, dtype=np.float64)
    pts = np.concatenate([node_world[..., :3, 3], skin_vertices(asset, node_world, rp.vertex)], axis=-2)
    out = (rp.weight[..., None] * pts[..., rp.index, :]).sum(-2)
    out[..., ~rp.shared, :] = np.nan
    return out


# ---------------------------------------------------------------- to our body frame

def heading(v: np.ndarray) -> np.ndarray:
    """(3,) a direction in a y-up frame -> (3,) its horizontal unit vector."""
    h = np.array([v[0], 0.0, v[2]])
    n = np.linalg.norm(h)
    if n < 1e-12:
        raise InputError("the rig's shoulders are straight above its hips; no heading")
    return h / n


def measure_withers(vertices: np.ndarray, joints: np.ndarray) -> float:
    """Withers height of a dog in our body frame (any units): the top of the mesh above its lowest vertex,
    in the band from the points of the shoulders (lArm/rArm; the rigs have no scapula joint) back by 20%
    of the hip-to-shoulder length. vertices (V, 3), joints (43, 3) with lArm, rArm, lLeg, rLeg finite."""
    z_arm = np.nanmean(joints[[JOINT_INDEX["lArm"], JOINT_INDEX["rArm"]], 2])
    z_hip = np.nanmean(joints[[JOINT_INDEX["lLeg"], JOINT_INDEX["rLeg"]], 2])
    length = z_arm - z_hip
    # the scapula top sits behind the point of shoulder (body.stance: 0.75 of its drop); the band stops
    # short of the neck, which rises in front of it, and is wide enough to hold low-poly vertices
    band = np.abs(vertices[:, 2] - (z_arm - 0.1 * length)) < 0.1 * length
    return float(vertices[band, 1].max() - vertices[:, 1].min())


def body_frame_transform(asset: SkinnedAsset, rig: str, withers_height: float = 0.55) -> np.ndarray:
    """(4, 4) similarity M, ``p_body = M @ [p_file, 1]``, from the rest pose: a turn about the vertical
    axis that points the dog (hips -> shoulders) along +z, a uniform scale to `withers_height` metres
    (default: DogParams' 0.55), the lowest rest vertex at y = 0 and the root joint above the origin.
    Poses sampled later are mapped with the same M (the dog moves and turns in our frame as in the file)."""
    rp = rig_points(asset, rig)
    rest = rest_nodes(asset)
    joints = external_joints(asset, rig, rest, rp)
    fwd = heading(0.5 * (joints[JOINT_INDEX["lArm"]] + joints[JOINT_INDEX["rArm"]])
                  - 0.5 * (joints[JOINT_INDEX["lLeg"]] + joints[JOINT_INDEX["rLeg"]]))
    up = np.array([0.0, 1.0, 0.0])
    R = np.stack([np.cross(up, fwd), up, fwd])          # rows: the file's directions of our x, y, z
    verts, jr = asset.vertices @ R.T, joints @ R.T
    scale = withers_height / measure_withers(verts, jr)
    root = jr[JOINT_INDEX["root"]]
    M = np.eye(4)
    M[:3, :3] = scale * R
    M[:3, 3] = -scale * np.array([root[0], verts[:, 1].min(), root[2]])
    return M


def transform_points(M: np.ndarray, points: np.ndarray) -> np.ndarray:
    """(4, 4) affine M applied to (..., 3) points (NaN rows stay NaN)."""
    points = np.asarray(points, dtype=np.float64)
    return points @ M[:3, :3].T + M[:3, 3]
