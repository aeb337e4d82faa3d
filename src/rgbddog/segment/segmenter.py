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

Speed (a few ms a frame): while a dog is tracked only the region it can have moved to is searched (the
previous mask's box grown by MAX_MOVE; the whole frame every FULL_EVERY frames, when the track is lost,
when what the region holds is cut by its border, or when the track holds something still and something
moves elsewhere); the large planes are kept while their sampled inliers still fit (`_planes_hold`);
pieces are labelled in one numba scan (`_step_label`); a piece's features come from up to
FEATURE_POINTS of its points, and the flatness RANSAC runs only for pieces that can still win.
`Segmenter.stats` counts the whole-frame and region searches and the plane fits.
"""
from __future__ import annotations

from collections import deque

import numpy as np
from numba import njit
from scipy import ndimage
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
FRAGMENT = 0.05                        # m: bits of the dog's thin parts (under MIN_AREA / 4) this close join it,
FAR_FRAGMENT, FAR_BIT_PX = 0.12, 2     # and bits of 2+ pixels this close that lie in its footprint (a far leg
                                       # seen between the near ones stands 5-12 cm behind them), and lone
                                       # readings this close off its rim, high off the floor (a tail's tip)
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
MOVING_SHARE = 0.3                     # auto: a sample frame in 3 shows a foreground object -> use it,
BG_CHECK_FRAMES, BG_CHECK_SHARE = 8, 0.5   # unless, on this many samples, the dog found against it is
                                       # mostly a part (under this share) of the one depth continuity finds
# tracking and motion
HISTORY = 6                            # frames: motion is the change against the oldest of these
RIM = 1                                # pixels: no-reading rim grown round the dog (grazing dropouts)
MOTION_GAIN = 6.0                      # score x (1 + 6 x the share of the piece that moved)
TRACK_GAIN = 2.0                       # score x (1 + 2 x its overlap with the previous frame's dog)
FLAT = 0.9                             # two planes hold this share of its points: a box or a chair, not a dog
TRACK_DIST = 0.4                       # m: the dog's centroid moves less than this between frames
FEATURE_POINTS = 2000                  # a piece's percentiles and extents from this many of its points
FLAT_POINTS = 600                      # and its flatness (a share to about +-2%)
JOIN_POINTS = 1500                     # the dog's points searched for pieces to join (a few cm apart at
                                       # most: small against JOIN)
# speed: the search region and the planes kept between frames
MAX_MOVE = 0.4                         # m a frame: the search region round the previous dog (6 m/s at 15
                                       # fps, a gallop); a dog that moved farther touches its border and
                                       # the whole frame is searched
FULL_EVERY = 15                        # frames: the whole frame is searched at least this often (a dog
                                       # entering elsewhere while the track holds something else)
STILL = 0.05                           # a track on a piece of which under 5% moved yields to motion
MOTION_GRID = 4                        # elsewhere, looked for on every 4th pixel both ways
PLANE_HOLD = 0.7                       # the planes are kept while this share of each one's sampled inliers
                                       # still lies on it (an occluder may hide 30%; a moved camera, most)
PLANE_CHECK = 200                      # inliers sampled per plane for that check
PLANE_EVERY = 30                       # frames: the planes are fitted again at least this often


SIGMA_A, SIGMA_B = 0.0012, 0.0008     # m, m per m^2: sigma_z's terms
STEP_MIN, STEP_TAN, STEP_SIGMAS = 0.03, 4.0, 4.0   # step_tol's terms


def sigma_z(z):
    """Axial noise (m) of a time-of-flight depth reading at z metres (Kinect v2 magnitude, as render.noise)."""
    return SIGMA_A + SIGMA_B * (np.asarray(z, float) - 0.5) ** 2


def step_tol(z, fx: float):
    """Largest depth step (m) between neighbouring pixels of one surface at z metres: a surface seen at
    up to 76 degrees (tan = 4) moves 4 pixel footprints (z / fx) per pixel, plus 4 sigma of noise; at
    least 3 cm. A dog 5 cm in front of a wall at 2 m is cut from it."""
    z = np.asarray(z, float)
    return np.maximum(STEP_MIN, STEP_TAN * z / fx + STEP_SIGMAS * sigma_z(z))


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

def _rays(cam: Intrinsics) -> np.ndarray:
    """(H, W, 2) normalised image coordinates (x/z, y/z): a pixel read at z metres is the point z (x, y, 1)."""
    v, u = np.mgrid[0:cam.height, 0:cam.width]
    return np.stack([(u - cam.cx) / cam.fx, (v - cam.cy) / cam.fy], -1)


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


def _percentiles(x: np.ndarray, qs) -> np.ndarray:
    """np.percentile(x, qs, axis=0) (linear interpolation) of (N, ...) x by a partial sort: the same
    values, a few times faster on the small arrays of a piece."""
    n = len(x)
    pos = np.asarray(qs, float) / 100.0 * (n - 1)
    lo = np.floor(pos).astype(int)
    hi = np.minimum(lo + 1, n - 1)
    part = np.partition(x, np.unique(np.r_[lo, hi]), axis=0)
    frac = (pos - lo).reshape((-1,) + (1,) * (x.ndim - 1))
    return part[lo] + (part[hi] - part[lo]) * frac


def _extents(pts2: np.ndarray) -> np.ndarray:
    """(N, 2) in-plane coordinates -> (2,) robust extents (3rd to 97th percentile) along their principal axes."""
    c = pts2 - pts2.mean(0)
    _, vecs = np.linalg.eigh(c.T @ c)
    proj = c @ vecs
    lo, hi = _percentiles(proj, [3, 97])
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
    planes, floor, _ = _large_planes(depth_m, cam, rng)
    return planes, floor


def _large_planes(depth_m: np.ndarray, cam: Intrinsics, rng: np.random.Generator):
    """`large_planes` -> (planes, floor, [(PLANE_CHECK,) flat pixel indices of each plane's inliers]):
    the pixels `_planes_hold` checks in later frames."""
    valid = (depth_m > 0) & (depth_m < MAX_DEPTH)
    idx = np.flatnonzero(valid)
    if len(idx) < 100:
        return [], None, []
    if len(idx) > SAMPLE:
        idx = rng.choice(idx, SAMPLE, replace=False)
    rays = _rays(cam).reshape(-1, 2)[idx]
    z = depth_m.reshape(-1)[idx]
    pts = np.concatenate([rays * z[:, None], z[:, None]], -1)
    tol = plane_tol(pts[:, 2])
    left = np.ones(len(pts), bool)
    planes, shares, checks = [], [], []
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
            on_idx = idx[sub[inl]]
            checks.append(on_idx[np.linspace(0, len(on_idx) - 1, min(PLANE_CHECK, len(on_idx))).astype(int)])
        left[sub[inl]] = False
    floor = None
    up = [k for k, (n, _) in enumerate(planes) if n @ np.array([0.0, -1.0, 0.0]) > np.cos(np.radians(70))]
    if up:
        floor = max(up, key=lambda k: shares[k])
    return planes, floor, checks


def _planes_hold(depth_m: np.ndarray, rays: np.ndarray, planes, checks) -> bool:
    """Do the planes of an earlier frame still fit this one? Each plane's checked pixels (flat indices)
    must mostly be read (half of them) and PLANE_HOLD of those read lie within `plane_tol` of it.
    depth_m (H, W) metres, rays (H*W, 2) `_rays`."""
    z_all = depth_m.reshape(-1)
    for (n, d), idx in zip(planes, checks):
        z = z_all[idx]
        read = (z > 0) & (z < MAX_DEPTH)
        if read.sum() < 0.5 * len(idx):
            return False
        z = z[read]
        dist = np.abs(z * (rays[idx[read]] @ n[:2] + n[2]) + d)
        if (dist < plane_tol(z)).mean() < PLANE_HOLD:
            return False
    return True


def _off_planes(depth_m: np.ndarray, rays: np.ndarray, valid: np.ndarray, planes, margin=None) -> np.ndarray:
    """Valid readings farther than `margin` (m, default `plane_margin`) from every large plane. depth_m
    (h, w) metres, rays (h, w, 2) their `_rays`: the point is z (x, y, 1), so n.p + d = z (n.(x, y, 1)) + d."""
    keep = valid.copy()
    margin = plane_margin(depth_m) if margin is None else margin
    for n, d in planes:
        keep &= np.abs(depth_m * (rays[..., 0] * n[0] + rays[..., 1] * n[1] + n[2]) + d) >= margin
    return keep


def pieces(depth_m: np.ndarray, keep: np.ndarray, fx: float) -> tuple[np.ndarray, int]:
    """Connected pieces of the (H, W) bool `keep` in which 4-neighbours join only across a depth step
    under `step_tol` -> (labels (H, W) int32, 0 = none, count), numbered in raster order of their first
    pixel (as ndimage.label)."""
    lab = np.zeros(depth_m.shape, np.int32)
    count = _step_label(np.ascontiguousarray(depth_m, np.float64), np.ascontiguousarray(keep, np.bool_),
                        float(fx), lab, STEP_MIN, STEP_TAN, STEP_SIGMAS, SIGMA_A, SIGMA_B)
    return lab, int(count)


@njit(cache=True)
def _root(parent, i):
    while parent[i] != i:
        parent[i] = parent[parent[i]]              # path halving
        i = parent[i]
    return i


@njit(cache=True)
def _step_label(depth, keep, fx, lab, step_min, step_tan, step_sigmas, sig_a, sig_b):
    """`pieces` by the two-pass scan: a pixel takes its left or upper neighbour's provisional label when
    the depth step to it is under step_tol (merging the two when both join), then the labels are
    resolved and renumbered 1.. in raster order. Writes lab, returns the count."""
    H, W = depth.shape
    parent = np.zeros(H * W // 2 + 2, np.int32)     # a 4-connected labelling needs at most half the pixels
    n = 0
    for y in range(H):
        for x in range(W):
            if not keep[y, x]:
                continue
            z = depth[y, x]
            left = up = 0
            if x > 0 and keep[y, x - 1]:
                step = abs(z - depth[y, x - 1])
                zm = min(z, depth[y, x - 1])
                if step < step_min or step < step_tan * zm / fx + step_sigmas * (sig_a + sig_b * (zm - 0.5) * (zm - 0.5)):
                    left = lab[y, x - 1]
            if y > 0 and keep[y - 1, x]:
                step = abs(z - depth[y - 1, x])
                zm = min(z, depth[y - 1, x])
                if step < step_min or step < step_tan * zm / fx + step_sigmas * (sig_a + sig_b * (zm - 0.5) * (zm - 0.5)):
                    up = lab[y - 1, x]
            if left and up:
                a, b = _root(parent, left), _root(parent, up)
                if a < b:
                    parent[b] = a
                elif b < a:
                    parent[a] = b
                lab[y, x] = left
            elif left or up:
                lab[y, x] = left + up
            else:
                n += 1
                parent[n] = n
                lab[y, x] = n
    final = np.zeros(n + 1, np.int32)
    count = 0
    for k in range(1, n + 1):
        r = _root(parent, k)
        if r == k:
            count += 1
            final[k] = count
        else:
            final[k] = final[r]                    # r < k: resolved already
    for y in range(H):
        for x in range(W):
            lab[y, x] = final[lab[y, x]]
    return count


@njit(cache=True)
def _group(lab, count):
    """(h, w) labels 0..count -> (order (n,) flat indices of the labelled pixels grouped by label, in
    raster order within each; starts (count + 2,): label k's pixels are order[starts[k]:starts[k + 1]])."""
    flat = lab.reshape(-1)
    starts = np.zeros(count + 2, np.int64)
    for v in flat:
        if v > 0:
            starts[v + 1] += 1
    for k in range(1, count + 2):
        starts[k] += starts[k - 1]
    fill = starts.copy()
    order = np.empty(starts[count + 1], np.int64)
    for i in range(len(flat)):
        v = flat[i]
        if v > 0:
            order[fill[v]] = i
            fill[v] += 1
    return order, starts


# ---------------------------------------------------------------- candidates

class _Piece:
    """One connected piece: its pixels (flat indices), 3D points and dog-likeness features (top,
    bottom, length; worked out when first asked for, on up to FEATURE_POINTS of its points)."""

    def __init__(self, pix: np.ndarray, pts: np.ndarray, cam: Intrinsics, floor):
        self.pix = pix
        self.pts = pts
        z = self.pts[:, 2]
        self.area = float((z * z).sum() / (cam.fx * cam.fy))
        self.centroid = self.pts.mean(0)
        self.lo, self.hi = pts.min(0), pts.max(0)        # its 3D box
        self.floor, self._length = floor, None

    def _features(self):
        p = _subsample(self.pts, FEATURE_POINTS)
        if self.floor is not None:
            n, d = self.floor
            h = p @ n + d
            self._top, self._bottom = (float(x) for x in _percentiles(h, [98, 2]))
            ext = _extents(p @ _plane_basis(n).T) if len(p) >= 3 else np.zeros(2)
        else:                                            # no floor seen: extents in 3D only
            c = p - p.mean(0)
            vals, vecs = np.linalg.eigh(c.T @ c)
            proj = c @ vecs[:, 1:]
            ext = np.diff(_percentiles(proj, [3, 97]), axis=0)[0] if len(p) >= 3 else np.zeros(2)
            self._top, self._bottom = float(ext.min()), 0.0   # its height: the smaller extent
        self._length = float(np.max(ext)) if len(ext) else 0.0

    @property
    def length(self) -> float:
        if self._length is None:
            self._features()
        return self._length

    @property
    def top(self) -> float:
        return self._top if self.length is not None else 0.0

    @property
    def bottom(self) -> float:
        return self._bottom if self.length is not None else 0.0

    def merged(self, other: "_Piece", cam: Intrinsics, floor) -> "_Piece":
        m = object.__new__(_Piece)
        m.pix = np.concatenate([self.pix, other.pix])
        m.pts = np.concatenate([self.pts, other.pts])
        m.area = self.area + other.area
        m.centroid = m.pts.mean(0)
        m.lo, m.hi = np.minimum(self.lo, other.lo), np.maximum(self.hi, other.hi)
        m.floor, m._length = floor, None
        return m

    def plausible(self) -> bool:
        return (MIN_LENGTH <= self.length <= MAX_LENGTH and MIN_TOP <= self.top <= MAX_TOP
                and self.bottom <= MAX_BOTTOM)

    def too_big(self) -> bool:
        return self.length > MAX_LENGTH or self.top > MAX_TOP

    def flatness(self, seed: int = 0) -> float:
        """Share of its points (subsampled) on its two best planes within 2.5 sigma (at least 8 mm): near
        1 for a box or a chair (flat faces), lower for a dog's curved body. RANSAC seeded by seed: the
        same piece gets the same value whichever pieces were looked at before."""
        rng = np.random.default_rng(seed)
        pts = _subsample(self.pts, FLAT_POINTS)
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
    seed: the RANSAC seed (the masks are deterministic); roi: while a dog is tracked, search only the
    region it can have moved to (the previous mask's box grown by MAX_MOVE) and the whole frame every
    FULL_EVERY frames, when the track is lost, or when what the region holds is cut by its border;
    roi=False searches the whole frame every time (slower, for comparison)."""

    def __init__(self, cam: Intrinsics, method: str = "auto", background=None, seed: int = 0, roi: bool = True):
        if method not in METHODS:
            raise InputError(f"segmentation method '{method}' is not one of {', '.join(METHODS)}")
        self.cam, self.method, self.seed, self.roi = cam, method, seed, roi
        self.rng = np.random.default_rng(seed)
        self.rays = _rays(cam)          # (H, W, 2), computed once
        self.bg = None                  # (H, W) background depth, 0 = unknown (anything read there is nearer)
        self.fg_below = None            # (H, W) foreground: read nearer than this (inf where no background)
        self.bg_planes, self.bg_floor = [], None
        self.moving = False             # the background shows something that moves
        self.prev = None                # previous frame's dog: (mask (H, W) bool, centroid (3,), box
                                        # (r0, r1, c0, c1), nearest z, share of it that moved)
        self.history = deque(maxlen=HISTORY)
        self.frames_since_full = 0      # frames searched in a region only since the last whole-frame search
        self.planes = None              # the frame planes kept between frames: (planes, floor, checks, age)
        self.stats = {"full": 0, "region": 0, "plane_fits": 0}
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
        self.fg_below = np.where(self.bg > 0, self.bg - fg_tol(self.bg), np.inf)
        self.bg_planes, self.bg_floor = large_planes(self.bg, self.cam, np.random.default_rng(self.seed))

    def prepare(self, sample_depths_m) -> "Segmenter":
        """Optional, before the first frame: up to SAMPLE_FRAMES depth frames (metres) spread over the
        recording. background and auto build the background depth from them (unless given frames of the
        empty scene); auto uses it when a third of the samples show a foreground object (something moved)
        and the background does not hold much of the dog (`_dog_in_background`)."""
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
        if self.moving and self.method == "auto" and self._dog_in_background(frames):
            self.moving = False
        return self

    def _dog_in_background(self, frames: np.ndarray) -> bool:
        """auto: does the recording's own background hold much of the dog (it stood, or walked in place
        on a treadmill, so only its legs moved)? On BG_CHECK_FRAMES of the sample frames, the dog found
        against the background and the one found by depth continuity: yes when, in most frames where both
        find one, the first lies inside the second and covers under BG_CHECK_SHARE of it (a continuity
        dog that is another object does not count)."""
        bg = Segmenter(self.cam, "background", seed=self.seed, roi=False)
        bg.bg, bg.fg_below, bg.bg_planes, bg.bg_floor = self.bg, self.fg_below, self.bg_planes, self.bg_floor
        cont = Segmenter(self.cam, "continuity", seed=self.seed, roi=False)
        part = both = 0
        for k in np.unique(np.linspace(0, len(frames) - 1, BG_CHECK_FRAMES).round().astype(int)):
            b, c = bg.mask(frames[k])[0], cont.mask(frames[k])[0]
            if b.any() and c.any():
                both += 1
                common = (b & c).sum()
                part += common >= 0.8 * b.sum() and common < BG_CHECK_SHARE * c.sum()
        return both > 0 and part > both / 2

    @property
    def resolved(self) -> str:
        """What runs: the method, or for auto 'background+continuity' or 'continuity'."""
        if self.method != "auto":
            return self.method
        return "background+continuity" if self.bg is not None and self.moving else "continuity"

    def _foreground(self, depth_m: np.ndarray, box=None) -> np.ndarray:
        """(H, W) depth -> bool foreground, or of the crop box (r0, r1, c0, c1) of it when depth_m is that crop."""
        below = self.fg_below if box is None else self.fg_below[box[0]:box[1], box[2]:box[3]]
        return (depth_m > 0) & (depth_m < MAX_DEPTH) & (depth_m < below)

    def _frame_planes(self, depth_m: np.ndarray):
        """The frame's large planes (`large_planes`), kept from earlier frames while they still fit
        (`_planes_hold`, at most PLANE_EVERY frames) -> (planes, floor index or None)."""
        kept = self.planes
        if (kept is None or kept[3] >= PLANE_EVERY
                or not _planes_hold(depth_m, self.rays.reshape(-1, 2), kept[0], kept[2])):
            planes, floor, checks = _large_planes(depth_m, self.cam, self.rng)
            self.stats["plane_fits"] += 1
            kept = (planes, floor, checks, 0)
        self.planes = kept[:3] + (kept[3] + 1,)
        return kept[0], kept[1]

    # -- per frame

    def mask(self, depth_m: np.ndarray) -> tuple[np.ndarray, str]:
        """(H, W) depth in metres (0 = no reading), the next frame in order -> ((H, W) bool mask, reason):
        reason "" when a dog was found, else why not (the mask is then empty)."""
        depth_m = np.asarray(depth_m, float)
        if depth_m.shape != (self.cam.height, self.cam.width):
            raise InputError(f"depth is {depth_m.shape[1]}x{depth_m.shape[0]} but the camera is "
                             f"{self.cam.width}x{self.cam.height}")
        empty = np.zeros(depth_m.shape, bool)
        if not ((depth_m > 0) & (depth_m < MAX_DEPTH)).any():
            self.prev = None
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
        if mode == "background":
            planes, fi = self.bg_planes, self.bg_floor
        else:
            planes, fi = self._frame_planes(depth_m)
            if mode != "continuity" and fi is None and self.bg_floor is not None:
                planes, fi = planes + [self.bg_planes[self.bg_floor]], len(planes)
        floor = planes[fi] if fi is not None else None
        H, W = depth_m.shape
        box = self._region() if self.roi else None
        if box is not None and self.prev[4] < STILL and self._moved_elsewhere(depth_m, box):
            box = None                  # the track holds something still, and something moves elsewhere
        found = None
        if box is not None:
            self.stats["region"] += 1
            self.frames_since_full += 1
            found = self._search(depth_m, box, planes, floor, mode)    # None: not found, or cut by the border
        if found is None:
            self.stats["full"] += 1
            self.frames_since_full = 0
            found = self._search(depth_m, (0, H, 0, W), planes, floor, mode)
        self.history.append(depth_m)
        if found is None:
            self.prev = None
            where = "nearer than the background " if mode != "continuity" else ""
            return empty, (f"no dog-like object {where}in the frame (none {MIN_LENGTH:g}-{MAX_LENGTH:g} m long "
                           f"and {MIN_TOP:g}-{MAX_TOP:g} m tall)")
        m, dog = found
        rows, cols = np.flatnonzero(m.any(1)), np.flatnonzero(m.any(0))
        self.prev = (m, dog.centroid, (rows[0], rows[-1] + 1, cols[0], cols[-1] + 1), float(dog.pts[:, 2].min()),
                     dog.moved if len(self.history) > 2 else 1.0)
        return m, ""

    def _moved_elsewhere(self, depth_m: np.ndarray, box) -> bool:
        """Did something of at least MIN_AREA move outside the crop box since the oldest kept frame?
        Checked on every MOTION_GRID-th pixel both ways, readings in both frames only (a dropout is no motion)."""
        if len(self.history) < 2:
            return False
        g = (slice(None, None, MOTION_GRID), slice(None, None, MOTION_GRID))
        a, b = depth_m[g], self.history[0][g]
        z = np.minimum(a, b)
        moved = (z > 0) & (np.abs(a - b) > step_tol(z, self.cam.fx))
        r0, r1, c0, c1 = (-(-x // MOTION_GRID) for x in box)
        moved[r0:r1, c0:c1] = False
        area = (z[moved] ** 2).sum() * MOTION_GRID ** 2 / (self.cam.fx * self.cam.fy)
        return area >= MIN_AREA

    def _region(self):
        """The crop (r0, r1, c0, c1) the tracked dog can be in now: its previous box grown by MAX_MOVE at its
        nearest depth; None (search the whole frame) without a track, every FULL_EVERY frames, or when
        the region would be most of the frame anyway."""
        if self.prev is None or self.frames_since_full + 1 >= FULL_EVERY:
            return None
        H, W = self.cam.height, self.cam.width
        r0, r1, c0, c1 = self.prev[2]
        z = max(self.prev[3], 0.1)
        gu, gv = int(np.ceil(self.cam.fx * MAX_MOVE / z)), int(np.ceil(self.cam.fy * MAX_MOVE / z))
        box = (max(r0 - gv, 0), min(r1 + gv, H), max(c0 - gu, 0), min(c1 + gu, W))
        return None if (box[1] - box[0]) * (box[3] - box[2]) > 0.6 * H * W else box

    def _search(self, depth_m, box, planes, floor, mode):
        """Find the dog in the crop box (r0, r1, c0, c1) of the frame -> ((H, W) bool mask, its _Piece), or
        None: no dog-like piece, or (in a crop smaller than the frame) the dog, a piece joined to it or its
        growth reaches the crop's border (it may go on outside: the caller searches the whole frame)."""
        r0, r1, c0, c1 = box
        H, W = depth_m.shape
        D = depth_m[r0:r1, c0:c1]
        rays = self.rays[r0:r1, c0:c1]
        valid = (D > 0) & (D < MAX_DEPTH)
        if mode == "continuity":
            keep = _off_planes(D, rays, valid, planes)
        else:
            keep = self._foreground(D, box)
        lab, count = pieces(D, keep, self.cam.fx)
        # pieces cut by the crop's border (not the image's): what they are outside it is unknown
        edges = [lab[0] if r0 > 0 else None, lab[-1] if r1 < H else None,
                 lab[:, 0] if c0 > 0 else None, lab[:, -1] if c1 < W else None]
        cut = np.zeros(count + 1, bool)
        for e in edges:
            if e is not None:
                cut[e] = True
        cut[0] = False
        old = self.history[0][r0:r1, c0:c1] if len(self.history) >= 2 else None
        prev = None
        if self.prev is not None:
            prev = (self.prev[0][r0:r1, c0:c1], self.prev[1])
        dog = self._choose(D, rays, lab, count, floor, cut, old, prev)
        if dog is None:
            return None
        m = np.zeros(D.shape, bool)
        m.reshape(-1)[dog.pix] = True
        if mode != "continuity":
            m = _grown(D, rays, valid, m, planes, self.cam.fx, self.cam.fy, cut_border=(r0 > 0, r1 < H, c0 > 0, c1 < W),
                       floor=floor)
            if m is None:
                return None
        full = np.zeros((H, W), bool)
        full[r0:r1, c0:c1] = m
        # dropouts enclosed by the dog are the dog (no reading there, but the silhouette covers them),
        # and so is a one-pixel rim without readings round it: a ToF sensor drops the dog's silhouette,
        # seen at a grazing angle. Worked on the dog's box only (the rest of the frame is not touched).
        rows, cols = np.flatnonzero(full.any(1)), np.flatnonzero(full.any(0))
        b0, b1 = max(rows[0] - RIM - 1, 0), min(rows[-1] + RIM + 2, H)
        a0, a1 = max(cols[0] - RIM - 1, 0), min(cols[-1] + RIM + 2, W)
        sub, dsub = full[b0:b1, a0:a1], depth_m[b0:b1, a0:a1]
        none = ~((dsub > 0) & (dsub < MAX_DEPTH))
        sub |= ndimage.binary_fill_holes(sub) & none
        sub |= ndimage.binary_dilation(sub, iterations=RIM) & none
        return full, dog

    def _choose(self, D, rays, lab, count, floor, cut, old, prev):
        """The dog among the pieces `lab` (count of them) of a crop: D (h, w) depth, rays (h, w, 2) its
        `_rays`, cut (count + 1,) bool pieces cut by the crop's border, old: the crop of the oldest kept
        frame or None, prev: (crop of the previous mask, its centroid) or None -> its _Piece, or None
        (none, or the best piece or one joined to it is cut)."""
        if count == 0:
            return None
        flat = lab.reshape(-1)
        Df = D.reshape(-1)
        areas = np.bincount(flat, weights=Df * Df, minlength=count + 1)[1:] / (self.cam.fx * self.cam.fy)
        big = np.flatnonzero(areas >= MIN_AREA / 4) + 1
        if len(big) == 0:
            return None
        order, starts = _group(lab, count)
        Rf = rays.reshape(-1, 2)
        cands = []
        for k in big:
            pix = order[starts[k]:starts[k + 1]]
            z = Df[pix]
            cands.append(_Piece(pix, np.concatenate([Rf[pix] * z[:, None], z[:, None]], 1), self.cam, floor))
        old_f = None if old is None else old.reshape(-1)         # crops: flattened (copied) once
        prev_f = None if prev is None else prev[0].reshape(-1)
        # score without the flatness penalty (at most 1); the penalty (a RANSAC per piece) is worked out
        # only for pieces that could still win (best first), which gives the same choice
        bound, moved_share = [], []
        for c in cands:
            s = c.likeness() if c.area >= MIN_AREA else 0.0
            moved = 0.0
            if s > 0:
                if old_f is not None:                    # moved since the oldest kept frame
                    o = old_f[c.pix]
                    zc = Df[c.pix]
                    moved = ((o <= 0) | (np.abs(o - zc) > step_tol(zc, self.cam.fx))).mean()
                    s *= 1.0 + MOTION_GAIN * moved
                if prev_f is not None:                   # the same dog as in the previous frame
                    overlap = prev_f[c.pix].mean()
                    near = max(0.0, 1.0 - np.linalg.norm(c.centroid - prev[1]) / TRACK_DIST)
                    s *= 1.0 + TRACK_GAIN * max(overlap, near)
            bound.append(s)
            moved_share.append(moved)
        best, best_score = -1, 0.0
        for k in np.argsort(bound)[::-1]:
            if bound[k] <= best_score:
                break
            s = bound[k] * (1.0 - 0.8 * np.clip((cands[k].flatness(self.seed) - FLAT) / 0.15, 0.0, 1.0))
            if s > best_score:
                best, best_score = int(k), s
        if best < 0:
            return None
        if cut[big[best]]:
            return None
        dog = cands[best]
        dog.moved = moved_share[best]
        # join the pieces an occlusion or a self-occlusion split off (a leg, the tail, a head behind a post)
        rest = [(c, bool(cut[big[k]])) for k, c in enumerate(cands) if k != best and not c.too_big()]
        for _ in range(3):
            if not rest:
                break
            tree = None
            joined, keep_rest = False, []
            for c, c_cut in rest:
                reach = max(JOIN, JOIN_SHARE * dog.length)
                # boxes farther apart than the reach cannot hold points within it
                gap = np.maximum(c.lo - dog.hi, dog.lo - c.hi).max()
                if gap < reach:
                    if tree is None:
                        tree = cKDTree(_subsample(dog.pts, JOIN_POINTS))
                    if tree.query(_subsample(c.pts, 400), k=1)[0].min() < reach:
                        if c_cut:
                            return None
                        m = dog.merged(c, self.cam, floor)
                        m.moved = dog.moved
                        if m.plausible():
                            dog, joined, tree = m, True, None
                            continue
                keep_rest.append((c, c_cut))
            rest = keep_rest
            if not joined:
                break
        if FRAGMENT > 0:
            dog = self._with_fragments(dog, lab, areas, order, starts, Df, Rf, floor, cut)
        return dog

    def _with_fragments(self, dog, lab, areas, order, starts, Df, Rf, floor, cut):
        """The dog with the pieces too small to be candidates (under MIN_AREA / 4) that lie near it in 3D
        (`_near_bits`): a thin tail or lower leg that the depth noise at its silhouette broke into bits, a
        far leg seen between the near ones, a tail's tip beyond a gap of unread pixels."""
        small = np.flatnonzero((areas < MIN_AREA / 4) & ~cut[1:]) + 1
        mask = np.zeros(lab.shape, bool)
        mask.reshape(-1)[dog.pix] = True
        pix, pts = _near_bits(lab, small, order, starts, Df, Rf, dog.pts, floor, _rim(mask))
        if len(pix) == 0:
            return dog
        bits = object.__new__(_Piece)
        bits.pix, bits.pts = pix, pts
        bits.area, bits.lo, bits.hi = 0.0, pts.min(0), pts.max(0)
        m = dog.merged(bits, self.cam, floor)
        m.area = dog.area + float((pts[:, 2] ** 2).sum() / (self.cam.fx * self.cam.fy))
        m.moved = dog.moved
        return m


def _near_bits(lab, ids, order, starts, Df, Rf, dog_pts, floor=None, rim=None):
    """The pixels of the pieces `ids` (labels of lab, grouped by `_group` as order, starts) that join the
    dog whose points are dog_pts (N, 3) -> (flat indices (M,), points (M, 3)): a piece with a point within
    FRAGMENT of the dog's; within FAR_FRAGMENT, a piece of FAR_BIT_PX pixels or more every point of which
    lies over the dog's footprint (`_in_footprint`: a far leg seen between the near ones, split from the
    body by the near leg), and, with a floor, a lone reading off the dog's rim and more than
    `plane_margin` off the floor (a thin tail's tip seen edge-on, beyond a gap of unread pixels; a mixed
    pixel sits on the rim, the floor's noise near the floor). Df (h*w,) depth, Rf (h*w, 2) rays of the
    crop; floor (n, d) or None; rim (h*w,) bool (`_rim`) or None (every piece on it)."""
    if len(ids) == 0:
        return np.zeros(0, int), np.zeros((0, 3))
    pix = np.concatenate([order[starts[k]:starts[k + 1]] for k in ids])
    z = Df[pix]
    pts = np.concatenate([Rf[pix] * z[:, None], z[:, None]], 1)
    which = lab.reshape(-1)[pix]
    outside = np.bincount(which, weights=~_in_footprint(pts, dog_pts, floor), minlength=len(starts))
    size = np.bincount(which, minlength=len(starts))
    on_rim = (np.bincount(which, weights=rim[pix], minlength=len(starts)) > 0 if rim is not None
              else np.ones(len(starts), bool))
    near = np.all((pts > dog_pts.min(0) - FAR_FRAGMENT) & (pts < dog_pts.max(0) + FAR_FRAGMENT), 1)
    if not near.any():
        return np.zeros(0, int), np.zeros((0, 3))
    pix, pts, which = pix[near], pts[near], which[near]
    dist = cKDTree(_subsample(dog_pts, JOIN_POINTS)).query(pts, k=1)[0]
    closest = np.full(len(starts), np.inf)
    np.minimum.at(closest, which, dist)
    far = closest < FAR_FRAGMENT
    take_piece = (closest < FRAGMENT) | (far & (size >= FAR_BIT_PX) & (outside == 0))
    if floor is not None:       # lone readings: off the dog's rim (a mixed pixel sits on it), and high
        high = np.bincount(which, weights=pts @ floor[0] + floor[1] > plane_margin(pts[:, 2]),
                           minlength=len(starts)) > 0       # enough off the floor not to be its noise
        take_piece |= far & (size == 1) & ~on_rim & high
    take = take_piece[which]
    return pix[take], pts[take]


def _rim(mask: np.ndarray) -> np.ndarray:
    """(h*w,) bool: the pixels of the (h, w) mask and their 8 neighbours (where a mixed pixel sits)."""
    return ndimage.binary_dilation(mask, np.ones((3, 3), bool)).reshape(-1)


def _in_footprint(pts, dog_pts, floor) -> np.ndarray:
    """(N,) bool: points (N, 3) over the dog's footprint on the floor as the camera sees it, and not above
    its top: its extent sideways and in depth along the floor, grown by FRAGMENT, and by FAR_FRAGMENT more
    on its far side (which the camera does not see); without a floor, its 3D box grown the same way (the
    camera's z as depth)."""
    if floor is None:
        lo, hi = dog_pts.min(0) - FRAGMENT, dog_pts.max(0) + FRAGMENT
        hi[2] += FAR_FRAGMENT
        return np.all((pts > lo) & (pts < hi), 1)
    n, d = floor
    ahead = np.array([0.0, 0.0, 1.0]) - n[2] * n          # the optical axis along the floor
    if np.linalg.norm(ahead) < 0.2:                        # looking almost straight down: no far side
        basis, far = _plane_basis(n), 0.0
    else:
        ahead /= np.linalg.norm(ahead)
        basis, far = np.stack([np.cross(n, ahead), ahead]), FAR_FRAGMENT
    q, q_dog = pts @ basis.T, dog_pts @ basis.T
    lo, hi = q_dog.min(0) - FRAGMENT, q_dog.max(0) + FRAGMENT
    hi[1] += far
    return np.all((q > lo) & (q < hi), 1) & (pts @ n + d <= (dog_pts @ n + d).max())


def _grown(depth_m, rays, valid, dog, planes, fx: float, fy: float, cut_border=(False, False, False, False),
           floor=None):
    """The dog's mask grown into readings the background test left out (a leg near the floor, seen in
    front of the floor just behind it; the paws, nearer the floor than `plane_margin`) that join it
    across small depth steps and lie more than `grow_margin` off every large plane; unchanged when
    growing would add more than GROW_LIMIT - 1 of its pixels (it ran into the scene); and the bits (under
    MIN_AREA / 4) of such readings near it in 3D (`_near_bits`; floor (n, d) or None). On a crop of the
    frame, cut_border (top, bottom, left, right) says which sides are cut from the frame: growth that
    reaches one of them -> None (it may go on outside)."""
    cand = _off_planes(depth_m, rays, valid, planes, grow_margin(depth_m))
    lab, count = pieces(depth_m, cand | dog, fx)
    take = np.zeros(count + 1, bool)
    take[lab[dog]] = True
    take[0] = False
    grown = take[lab] | dog
    if grown.sum() > GROW_LIMIT * dog.sum():
        return dog
    if FRAGMENT > 0:       # and bits of it the gaps at its silhouette cut off (a paw below a dropout)
        Df, Rf = depth_m.reshape(-1), rays.reshape(-1, 2)
        areas = np.bincount(lab.reshape(-1), weights=Df * Df, minlength=count + 1) / (fx * fy)
        order, starts = _group(lab, count)
        on = np.flatnonzero(grown.reshape(-1))
        small = np.flatnonzero(~take & (areas < MIN_AREA / 4))
        pix, _ = _near_bits(lab, small[small > 0], order, starts, Df, Rf,
                            np.concatenate([Rf[on] * Df[on, None], Df[on, None]], 1), floor, _rim(grown))
        grown.reshape(-1)[pix] = True
    for side, cut in zip((grown[0], grown[-1], grown[:, 0], grown[:, -1]), cut_border):
        if cut and side.any():
            return None
    return grown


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
