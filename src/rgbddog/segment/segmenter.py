"""Segmentation as a stage: which pixels of each depth frame are the dog, frame after frame.

    seg = Segmenter(cam, "auto")                  # or "continuity", "background", "floor"
    seg.prepare(sample_depths_m)                  # optional: ~50 frames spread over the recording
    for depth_m in frames:                        # in order: the segmenter tracks the dog
        mask, reason = seg.mask(depth_m)          # (H, W) bool; reason "" or why no dog was found

Methods (docs/segmentation.md has the rules, the thresholds and why, and the measured IoU):

- continuity: large planes (floor, walls, table tops: many RANSAC inliers AND a wide metric extent
  both ways) are removed; the rest is cut into pieces in which neighbouring pixels join only across a
  small depth step (`step_tol`); pieces are scored by dog-likeness in metres (length, height above the
  floor, standing on it), by motion over the last frames and by overlap with the previous frame's dog.
- background: per-pixel background depth (a high percentile over the sample frames, since the dog is
  nearer than what it hides, or the median of frames of the empty scene); foreground = clearly nearer
  than it (`fg_tol`); then the same pieces and scores.
- auto: background + continuity (foreground pixels minus the large planes) when a background can be
  built and shows something moving; else continuity.
- floor: the older rule (`floor.mask_from_depth`: floor plane removed, largest blob), for comparison.

Thresholds come from dog sizes (chihuahua to great dane) and the depth sensor's noise
(`sigma_z`, the Kinect v2's axial noise), not from one scene.
"""
from __future__ import annotations

from collections import deque

import numpy as np
from scipy import ndimage
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

from ..camera import Intrinsics
from ..errors import InputError
from .floor import lsq_plane, mask_from_depth

METHODS = ("auto", "continuity", "background", "floor")

MAX_DEPTH = 6.0            # m: farther readings are ignored (beyond every ToF sensor's range)
# a dog, metres: from a chihuahua (0.2 m tall, 0.25 m long) to a great dane with its head up (1.1 m, 1.2 m)
MIN_LENGTH, MAX_LENGTH = 0.10, 1.6     # longest horizontal extent of the visible surface
MIN_TOP, MAX_TOP = 0.08, 1.3           # its highest point above the floor (a person is taller)
MAX_BOTTOM = 0.6                       # its lowest point above the floor (jumping, on a sofa)
STAND = 0.12                           # lowest point under this: it stands on the floor
MIN_AREA = 0.004                       # m^2 of visible surface (6 x 6 cm): smaller pieces are noise
JOIN = 0.12                            # m: pieces closer than this in 3D (occlusion splits) are one dog,
JOIN_SHARE = 0.25                      # or closer than this share of the dog's length (a big dog's far
                                       # legs stand 15-25 cm behind its near ones)
GROW_LIMIT = 1.5                       # growing may add at most half the dog's pixels again
# large planes
PLANE_MIN_EXTENT = 0.9                 # m, both ways: wider than any flat patch of a dog
PLANE_MIN_SHARE = 0.04                 # of the sampled points
MAX_PLANES = 4
SAMPLE = 6000                          # points sampled per frame for the plane search
RANSAC_ITERS = 150
# background
BG_PERCENTILE = 80                     # the dog may cover a pixel in up to 80% of the sample frames
SAMPLE_FRAMES = 50
MIN_BG_FRAMES = 10
MOVING_SHARE = 0.3                     # auto: a sample frame in 3 shows a foreground object -> use it
# tracking and motion
HISTORY = 6                            # frames: motion is the change against the oldest of these
RIM = 1                                # pixels: no-reading rim grown round the dog (grazing dropouts)
MOTION_GAIN = 6.0                      # score x (1 + 6 x the share of the piece that moved)
TRACK_GAIN = 2.0                       # score x (1 + 2 x its overlap with the previous frame's dog)
FLAT = 0.9                             # two planes hold this share of its points: a box or a chair, not a dog
TRACK_DIST = 0.4                       # m: the dog's centroid moves less than this between frames


def sigma_z(z):
    """Axial noise (m) of a time-of-flight depth reading at z metres (Kinect v2 magnitude, as render.noise)."""
    return 0.0012 + 0.0008 * (np.asarray(z, float) - 0.5) ** 2


def step_tol(z, fx: float):
    """Largest depth step (m) between neighbouring pixels of one surface at z metres: a surface seen at
    up to 76 degrees (tan = 4) moves 4 pixel footprints (z / fx) per pixel, plus 4 sigma of noise; at
    least 3 cm. A dog 5 cm in front of a wall at 2 m is cut from it."""
    z = np.asarray(z, float)
    return np.maximum(0.03, 4.0 * z / fx + 4.0 * sigma_z(z))


def plane_tol(z):
    """Distance (m) of a reading from a plane it lies on: 4 sigma of noise, at least 2 cm (RANSAC)."""
    return np.maximum(0.02, 4.0 * sigma_z(z))


def plane_margin(z):
    """Readings this close (m) to a large plane are removed with it: 5 sigma, at least 3 cm (grazing floor)."""
    return np.maximum(0.03, 5.0 * sigma_z(z))


def grow_margin(z):
    """Readings this close (m) to a large plane are not grown into: 2.5 sigma, at least 1.2 cm (a paw's
    lowest centimetre stays with the floor; the plane_margin of 3 cm would take a short dog's paws)."""
    return np.maximum(0.012, 2.5 * sigma_z(z))


def fg_tol(z):
    """Foreground: nearer than the background by this much (m): 6 sigma, at least 4 cm."""
    return np.maximum(0.04, 6.0 * sigma_z(z))


# ---------------------------------------------------------------- geometry

def _points(depth_m: np.ndarray, cam: Intrinsics) -> np.ndarray:
    H, W = depth_m.shape
    v, u = np.mgrid[0:H, 0:W]
    return np.stack([(u - cam.cx) / cam.fx * depth_m, (v - cam.cy) / cam.fy * depth_m, depth_m], -1)


def _ransac(pts: np.ndarray, tol: np.ndarray, rng: np.random.Generator, iters: int = RANSAC_ITERS):
    """Best plane of (N, 3) points with per-point tolerances (N,) -> (n, d, inliers) or None. All
    hypotheses scored in one matrix product, then refitted by least squares on the inliers."""
    if len(pts) < 3:
        return None
    a, b, c = (pts[rng.integers(0, len(pts), iters)] for _ in range(3))
    n = np.cross(b - a, c - a)
    norm = np.linalg.norm(n, axis=1)
    ok = norm > 1e-9
    if not ok.any():
        return None
    n, a = n[ok] / norm[ok, None], a[ok]
    d = -np.einsum("ij,ij->i", n, a)
    counts = (np.abs(pts @ n.T + d) < tol[:, None]).sum(0)
    k = int(np.argmax(counts))
    nk, dk = n[k], d[k]
    inl = np.abs(pts @ nk + dk) < tol
    if inl.sum() >= 3:
        cen, m = lsq_plane(pts[inl])
        nk = m if m @ nk >= 0 else -m
        dk = -nk @ cen
        inl = np.abs(pts @ nk + dk) < tol
    return nk, float(dk), inl


def _extents(pts2: np.ndarray) -> np.ndarray:
    """(N, 2) in-plane coordinates -> (2,) robust extents (3rd to 97th percentile) along their principal axes."""
    c = pts2 - pts2.mean(0)
    _, vecs = np.linalg.eigh(c.T @ c)
    proj = c @ vecs
    lo, hi = np.percentile(proj, [3, 97], axis=0)
    return hi - lo


def _plane_basis(n: np.ndarray) -> np.ndarray:
    a = np.array([1.0, 0.0, 0.0]) if abs(n[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    e1 = np.cross(n, a)
    e1 /= np.linalg.norm(e1)
    return np.stack([e1, np.cross(n, e1)])


def large_planes(depth_m: np.ndarray, cam: Intrinsics, rng: np.random.Generator):
    """The large planes of a frame (floor, walls): sequential RANSAC over sampled readings; a plane is
    kept when it holds PLANE_MIN_SHARE of the samples and its inliers span PLANE_MIN_EXTENT both ways.
    -> (planes [(n (3,), d)] with n towards the camera (d > 0), index of the floor or None). The floor:
    the plane with the most inliers among those facing up (normal within 70 degrees of the image's up, -y)."""
    valid = (depth_m > 0) & (depth_m < MAX_DEPTH)
    idx = np.flatnonzero(valid)
    if len(idx) < 100:
        return [], None
    if len(idx) > SAMPLE:
        idx = rng.choice(idx, SAMPLE, replace=False)
    pts = _points(depth_m, cam).reshape(-1, 3)[idx]
    tol = plane_tol(pts[:, 2])
    left = np.ones(len(pts), bool)
    planes, shares = [], []
    for _ in range(MAX_PLANES + 2):
        if left.sum() < 100 or len(planes) >= MAX_PLANES:
            break
        sub = np.flatnonzero(left)
        found = _ransac(pts[sub], tol[sub], rng)
        if found is None:
            break
        n, d, inl = found
        share = inl.sum() / len(pts)
        if share < PLANE_MIN_SHARE:
            break
        on = pts[sub][inl]
        if _extents(on @ _plane_basis(n).T).min() >= PLANE_MIN_EXTENT:
            planes.append((n, d) if d > 0 else (-n, -d))
            shares.append(share)
        left[sub[inl]] = False
    floor = None
    up = [k for k, (n, _) in enumerate(planes) if n @ np.array([0.0, -1.0, 0.0]) > np.cos(np.radians(70))]
    if up:
        floor = max(up, key=lambda k: shares[k])
    return planes, floor


def _off_planes(P: np.ndarray, valid: np.ndarray, planes, margin=None) -> np.ndarray:
    """Valid readings farther than `margin` (m, default `plane_margin`) from every large plane."""
    keep = valid.copy()
    margin = plane_margin(P[..., 2]) if margin is None else margin
    for n, d in planes:
        keep &= np.abs(P @ n + d) >= margin
    return keep


def pieces(depth_m: np.ndarray, keep: np.ndarray, fx: float) -> tuple[np.ndarray, int]:
    """Connected pieces of the (H, W) bool `keep` in which 4-neighbours join only across a depth step
    under `step_tol` -> (labels (H, W) int, 0 = none, count)."""
    H, W = depth_m.shape
    ids = np.arange(H * W).reshape(H, W)
    rows, cols = [], []
    for sa, sb in (((slice(None), slice(0, -1)), (slice(None), slice(1, None))),      # right neighbours
                   ((slice(0, -1), slice(None)), (slice(1, None), slice(None)))):     # neighbours below
        da, db = depth_m[sa], depth_m[sb]
        ok = keep[sa] & keep[sb] & (np.abs(da - db) < step_tol(np.minimum(da, db), fx))
        rows.append(ids[sa][ok])
        cols.append(ids[sb][ok])
    r, c = np.concatenate(rows), np.concatenate(cols)
    g = coo_matrix((np.ones(len(r), np.int8), (r, c)), shape=(H * W, H * W))
    _, lab = connected_components(g, directed=False)
    lab = lab.reshape(H, W)
    lab[~keep] = -1
    # renumber the kept ones 1..count
    uniq, inv = np.unique(lab[keep], return_inverse=True)
    out = np.zeros((H, W), int)
    out[keep] = inv + 1
    return out, len(uniq)


# ---------------------------------------------------------------- candidates

class _Piece:
    """One connected piece: its pixels (flat indices), 3D points and dog-likeness features."""

    def __init__(self, pix: np.ndarray, P: np.ndarray, cam: Intrinsics, floor):
        self.pix = pix
        self.pts = P[pix]
        z = self.pts[:, 2]
        self.area = float((z * z).sum() / (cam.fx * cam.fy))
        self.centroid = self.pts.mean(0)
        self._features(floor)

    def _features(self, floor):
        p = self.pts
        if floor is not None:
            n, d = floor
            h = p @ n + d
            self.top, self.bottom = (float(x) for x in np.percentile(h, [98, 2]))
            ext = _extents(p @ _plane_basis(n).T) if len(p) >= 3 else np.zeros(2)
        else:                                            # no floor seen: extents in 3D only
            c = p - p.mean(0)
            vals, vecs = np.linalg.eigh(c.T @ c)
            proj = c @ vecs[:, 1:]
            ext = np.diff(np.percentile(proj, [3, 97], axis=0), axis=0)[0] if len(p) >= 3 else np.zeros(2)
            self.top, self.bottom = float(ext.min()), 0.0   # its height: the smaller extent
        self.length = float(np.max(ext)) if len(ext) else 0.0

    def merged(self, other: "_Piece", cam: Intrinsics, floor) -> "_Piece":
        m = object.__new__(_Piece)
        m.pix = np.concatenate([self.pix, other.pix])
        m.pts = np.concatenate([self.pts, other.pts])
        m.area = self.area + other.area
        m.centroid = m.pts.mean(0)
        m._features(floor)
        return m

    def plausible(self) -> bool:
        return (MIN_LENGTH <= self.length <= MAX_LENGTH and MIN_TOP <= self.top <= MAX_TOP
                and self.bottom <= MAX_BOTTOM)

    def too_big(self) -> bool:
        return self.length > MAX_LENGTH or self.top > MAX_TOP

    def flatness(self, rng: np.random.Generator) -> float:
        """Share of its points (subsampled) on its two best planes within 2.5 sigma (at least 8 mm): near
        1 for a box or a chair (flat faces), lower for a dog's curved body."""
        pts = _subsample(self.pts, 1500)
        tol = np.maximum(0.008, 2.5 * sigma_z(pts[:, 2]))
        held, left = 0, np.ones(len(pts), bool)
        for _ in range(2):
            sub = np.flatnonzero(left)
            if len(sub) < 3:
                break
            found = _ransac(pts[sub], tol[sub], rng, 100)
            if found is None:
                break
            held += int(found[2].sum())
            left[sub[found[2]]] = False
        return held / len(pts)

    def likeness(self) -> float:
        """Dog-likeness in [0, 1]: the visible area (saturating at a small dog's side, 0.03 m^2) and
        standing on the floor; 0 when not plausible."""
        if not self.plausible():
            return 0.0
        size = min(1.0, self.area / 0.03)
        stand = 1.0 if self.bottom <= STAND else float(np.exp(-(self.bottom - STAND) / 0.15))
        return size * stand


def _subsample(pts: np.ndarray, k: int) -> np.ndarray:
    return pts if len(pts) <= k else pts[np.linspace(0, len(pts) - 1, k).astype(int)]


# ---------------------------------------------------------------- the stage

class Segmenter:
    """The dog's mask frame by frame (module doc). cam: the depth camera; method: one of METHODS;
    background: (K, H, W) depth frames in metres of the empty scene (--background DIR), or None;
    seed: the RANSAC seed (the masks are deterministic)."""

    def __init__(self, cam: Intrinsics, method: str = "auto", background=None, seed: int = 0):
        if method not in METHODS:
            raise InputError(f"segmentation method '{method}' is not one of {', '.join(METHODS)}")
        self.cam, self.method, self.seed = cam, method, seed
        self.rng = np.random.default_rng(seed)
        self.bg = None                  # (H, W) background depth, 0 = unknown (anything read there is nearer)
        self.bg_planes, self.bg_floor = [], None
        self.moving = False             # the background shows something that moves
        self.prev = None                # previous frame's dog: (mask flat indices set as bool image, centroid)
        self.history = deque(maxlen=HISTORY)
        if background is not None:
            bg = np.asarray(background, float)
            if bg.ndim == 2:
                bg = bg[None]
            self._set_background(bg, 50)
            self.moving = True

    # -- setup

    def _set_background(self, frames: np.ndarray, percentile: float) -> None:
        if frames.shape[1:] != (self.cam.height, self.cam.width):
            raise InputError(f"background frames are {frames.shape[2]}x{frames.shape[1]} but the camera is "
                             f"{self.cam.width}x{self.cam.height}")
        self.bg = background_depth(frames, percentile)
        self.bg_planes, self.bg_floor = large_planes(self.bg, self.cam, np.random.default_rng(self.seed))

    def prepare(self, sample_depths_m) -> "Segmenter":
        """Optional, before the first frame: up to SAMPLE_FRAMES depth frames (metres) spread over the
        recording. background and auto build the background depth from them (unless given frames of the
        empty scene); auto uses it when a third of the samples show a foreground object (something moved)."""
        if self.method not in ("background", "auto") or self.bg is not None and self.moving:
            return self
        frames = np.asarray(sample_depths_m, float)
        if len(frames) < MIN_BG_FRAMES:
            return self
        self._set_background(frames, BG_PERCENTILE)
        shows = 0
        for f in frames:
            fg = self._foreground(f)
            lab, count = ndimage.label(fg)
            if count:
                z = np.where(fg, f, 0.0)
                areas = ndimage.sum(z * z, lab, range(1, count + 1)) / (self.cam.fx * self.cam.fy)
                shows += bool((areas >= 2 * MIN_AREA).any())
        self.moving = shows >= MOVING_SHARE * len(frames)
        return self

    @property
    def resolved(self) -> str:
        """What runs: the method, or for auto 'background+continuity' or 'continuity'."""
        if self.method != "auto":
            return self.method
        return "background+continuity" if self.bg is not None and self.moving else "continuity"

    def _foreground(self, depth_m: np.ndarray) -> np.ndarray:
        valid = (depth_m > 0) & (depth_m < MAX_DEPTH)
        return valid & ((self.bg <= 0) | (depth_m < self.bg - fg_tol(np.where(self.bg > 0, self.bg, depth_m))))

    # -- per frame

    def mask(self, depth_m: np.ndarray) -> tuple[np.ndarray, str]:
        """(H, W) depth in metres (0 = no reading), the next frame in order -> ((H, W) bool mask, reason):
        reason "" when a dog was found, else why not (the mask is then empty)."""
        depth_m = np.asarray(depth_m, float)
        if depth_m.shape != (self.cam.height, self.cam.width):
            raise InputError(f"depth is {depth_m.shape[1]}x{depth_m.shape[0]} but the camera is "
                             f"{self.cam.width}x{self.cam.height}")
        empty = np.zeros(depth_m.shape, bool)
        valid = (depth_m > 0) & (depth_m < MAX_DEPTH)
        if not valid.any():
            return empty, "no valid depth readings in the frame"
        if self.method == "floor":
            try:
                return mask_from_depth(depth_m, self.cam.fx, self.cam.fy, self.cam.cx, self.cam.cy), ""
            except InputError as e:
                return empty, str(e)
        mode = self.resolved
        if mode == "background" and self.bg is None:
            raise InputError("the background method needs a background: call prepare() with at least "
                             f"{MIN_BG_FRAMES} frames, or give frames of the empty scene (--background DIR)")
        P = _points(depth_m, self.cam)
        if mode == "continuity":
            planes, fi = large_planes(depth_m, self.cam, self.rng)
            keep = _off_planes(P, valid, planes)
        elif mode == "background":
            planes, fi = self.bg_planes, self.bg_floor
            keep = self._foreground(depth_m)
        else:                                            # background+continuity
            planes, fi = large_planes(depth_m, self.cam, self.rng)
            if fi is None and self.bg_floor is not None:
                planes, fi = planes + [self.bg_planes[self.bg_floor]], len(planes)
            keep = self._foreground(depth_m)
        floor = planes[fi] if fi is not None else None
        found = self._choose(depth_m, P, keep, floor)
        self.history.append(depth_m)
        if found is None:
            self.prev = None
            where = "nearer than the background " if mode != "continuity" else ""
            return empty, (f"no dog-like object {where}in the frame (none {MIN_LENGTH:g}-{MAX_LENGTH:g} m long "
                           f"and {MIN_TOP:g}-{MAX_TOP:g} m tall)")
        m = empty.reshape(-1).copy()
        m[found.pix] = True
        m = m.reshape(depth_m.shape)
        if mode != "continuity":
            m = _grown(depth_m, P, valid, m, planes, self.cam.fx)
        # dropouts enclosed by the dog are the dog (no reading there, but the silhouette covers them)
        m |= ndimage.binary_fill_holes(m) & ~valid
        # and so is a one-pixel rim without readings round it: a ToF sensor drops the dog's silhouette,
        # seen at a grazing angle
        m |= ndimage.binary_dilation(m, iterations=RIM) & ~valid
        self.prev = (m, found.centroid)
        return m, ""

    def _choose(self, depth_m, P, keep, floor):
        lab, count = pieces(depth_m, keep, self.cam.fx)
        if count == 0:
            return None
        flat = lab.reshape(-1)
        z2 = (depth_m.reshape(-1) ** 2)
        areas = np.bincount(flat, weights=z2, minlength=count + 1)[1:] / (self.cam.fx * self.cam.fy)
        big = np.flatnonzero(areas >= MIN_AREA / 4) + 1
        if len(big) == 0:
            return None
        order = np.argsort(flat, kind="stable")
        starts = np.searchsorted(flat[order], np.arange(count + 2))
        Pf = P.reshape(-1, 3)
        cands = [_Piece(order[starts[k]:starts[k + 1]], Pf, self.cam, floor) for k in big]
        old = self.history[0] if len(self.history) >= 2 else None
        scores = []
        for c in cands:
            s = c.likeness() if c.area >= MIN_AREA else 0.0
            if s > 0:
                s *= 1.0 - 0.8 * np.clip((c.flatness(self.rng) - FLAT) / 0.15, 0.0, 1.0)
                if old is not None:                      # moved since the oldest kept frame
                    o = old.reshape(-1)[c.pix]
                    zc = depth_m.reshape(-1)[c.pix]
                    moved = ((o <= 0) | (np.abs(o - zc) > step_tol(zc, self.cam.fx))).mean()
                    s *= 1.0 + MOTION_GAIN * moved
                if self.prev is not None:                # the same dog as in the previous frame
                    pm, pc = self.prev
                    overlap = pm.reshape(-1)[c.pix].mean()
                    near = max(0.0, 1.0 - np.linalg.norm(c.centroid - pc) / TRACK_DIST)
                    s *= 1.0 + TRACK_GAIN * max(overlap, near)
            scores.append(s)
        best = int(np.argmax(scores))
        if scores[best] <= 0:
            return None
        dog = cands[best]
        # join the pieces an occlusion or a self-occlusion split off (a leg, the tail, a head behind a post)
        rest = [c for k, c in enumerate(cands) if k != best and not c.too_big()]
        for _ in range(3):
            if not rest:
                break
            tree = cKDTree(_subsample(dog.pts, 4000))
            joined, keep_rest = False, []
            for c in rest:
                dist = tree.query(_subsample(c.pts, 400), k=1)[0].min()
                if dist < max(JOIN, JOIN_SHARE * dog.length):
                    m = dog.merged(c, self.cam, floor)
                    if m.plausible():
                        dog, joined = m, True
                        tree = cKDTree(_subsample(dog.pts, 4000))
                        continue
                keep_rest.append(c)
            rest = keep_rest
            if not joined:
                break
        return dog


def _grown(depth_m, P, valid, dog, planes, fx: float) -> np.ndarray:
    """The dog's mask grown into readings the background test left out (a leg near the floor, seen in
    front of the floor just behind it; the paws, nearer the floor than `plane_margin`) that join it
    across small depth steps and lie more than `grow_margin` off every large plane; unchanged when
    growing would add more than GROW_LIMIT - 1 of its pixels (it ran into the scene)."""
    cand = valid & _off_planes(P, valid, planes, grow_margin(P[..., 2]))
    lab, _ = pieces(depth_m, cand | dog, fx)
    ids = np.unique(lab[dog])
    grown = np.isin(lab, ids[ids > 0]) | dog
    return grown if grown.sum() <= GROW_LIMIT * dog.sum() else dog


def background_depth(frames_m: np.ndarray, percentile: float = BG_PERCENTILE) -> np.ndarray:
    """(K, H, W) depth frames (metres, 0 = no reading) -> (H, W) background depth: the `percentile` of each
    pixel's readings (the dog is nearer than what it hides, so a high percentile skips it while it covers
    the pixel in fewer than that share of the frames); 0 where under half the frames have a reading."""
    f = np.asarray(frames_m, float)
    valid = (f > 0) & (f < MAX_DEPTH)
    count = valid.sum(0)
    with np.errstate(all="ignore"):
        srt = np.sort(np.where(valid, f, np.inf), axis=0)          # readings first, inf (none) last
        k = np.clip(np.round((count - 1) * percentile / 100.0).astype(int), 0, len(f) - 1)
        bg = np.take_along_axis(srt, k[None], 0)[0]
    bg[(count < 0.5 * len(f)) | ~np.isfinite(bg)] = 0.0
    return bg


class SpreadSample:
    """Up to n items spread evenly over a stream, kept as it goes by (`offer` each item in order; `items`
    at the end): with a known length, every length/n-th; else every k-th, k doubling whenever 2n are
    kept (bounded memory), thinned to n at the end."""

    def __init__(self, n: int = SAMPLE_FRAMES, length: int | None = None):
        self.n, self.pos, self.step, self.kept = n, 0, 1, []
        self.want = None if length is None else set(
            np.unique(np.linspace(0, max(length - 1, 0), min(n, length)).round().astype(int)).tolist())

    def offer(self, item) -> None:
        if self.want is not None:
            if self.pos in self.want:
                self.kept.append(item)
        elif self.pos % self.step == 0:
            self.kept.append(item)
            if len(self.kept) >= 2 * self.n:
                self.kept, self.step = self.kept[::2], self.step * 2
        self.pos += 1

    @property
    def items(self) -> list:
        k = self.kept
        return [k[i] for i in np.unique(np.linspace(0, len(k) - 1, self.n).round().astype(int))] if len(k) > self.n else k


def spread_sample(frames, n: int = SAMPLE_FRAMES, length: int | None = None) -> list:
    """Up to n items spread evenly over an iterable (e.g. a recording's depth frames), one pass (`SpreadSample`)."""
    sample = SpreadSample(n, length)
    for f in frames:
        sample.offer(f)
    return sample.items
