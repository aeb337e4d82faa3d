"""Synthetic training data: dogs x motions (and mirror images) x cameras -> HDF5 shards.

A config (JSON) names the dogs (presets and random seeds), the motions
(generated actions, and optionally BVH files), the camera rig, the noise and
the splits. The work is cut into shards, one per (dog, motion, mirrored)
unit; each shard renders its frames from every rig camera and keeps a frame
only when all joints project inside the image (the paper's rule). A shard is
written to a temporary name and renamed when complete, so a killed run
leaves only finished, verified shards, and rerunning skips them.

`test_actions` names generated actions or capture clips (file stem without
"_joint_pos.txt"); a shard is in the test split when its dog or its motion is.

Other people's rigged meshes (`external_meshes`: .glb paths, e.g. the Quaternius dogs) are bound to
our skeleton (`motion.external_bind`) and join the dogs, each unit at a random withers height
(`external_withers`); with `external_clips` each file's own animations are units too (its own skinning,
our joints found on it per frame). docs/external_meshes.md.

Per sample a shard stores: the masked depth crop (uint16 mm, size x size),
the dog mask crop, the crop transform (a, bx, by), J3D256, joints in camera
space (m), their full-image pixels, the camera (intrinsics and pose), and the
frame index (with `keep_unmasked`, also `depth_full`: the same crop before the mask cut); per shard
the dog, motion, split and mirrored flag. Heatmaps are
made on the fly from J3D256 (`targets.heatmaps`).
"""
from __future__ import annotations

import contextlib
import functools
import hashlib
import json
import os
import re
import socket
import sys
import threading
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from ..body.dog import make_dog
from ..body.params import ANATOMY_VERSIONS, load_params, random_params
from ..camera import SENSORS, Intrinsics, orbit_pose
from ..errors import InputError
from ..files import atomic_write_text, pid_alive
from ..motion.generate import ACTIONS, ActionSpec, generate
from ..motion.poseset import mirror_motion
from ..render import NOISE_MODELS
from ..render.frames import render_posed, render_views
from .targets import crop_transform, normalise_joints

FORMAT = "rgbddog-shard-v1"


@dataclass(frozen=True)
class DatasetConfig:
    """See docs/rendering.md for an example file."""
    dogs: tuple[str, ...] = ("labrador", "beagle")
    random_dogs: int = 0                     # plus random dogs, seeds start..start+N-1
    random_dog_start: int = 0                # first random-dog seed (test sets use seeds training never saw)
    actions: tuple[str, ...] = ("walk", "trot")
    captures: tuple[str, ...] = ()           # 27-joint capture files, retargeted to every dog
    capture_seconds: float = 0.0             # > 0: a seeded window of this length per shard, not the whole clip
    motions_per_dog: int = 0                 # > 0: each dog gets this many of the motions (balanced), not all
    seconds: float = 2.0
    frame_step: int = 6                      # every k-th frame of each motion (60 fps -> 10 fps)
    cameras: int = 8                         # rig size (the paper: up to 30)
    camera_distance: tuple[float, float] = (1.5, 4.0)
    camera_elevation: tuple[float, float] = (0.0, 45.0)
    sensor: str = "kinect_v2"
    noise: str = "kinect_v2"
    mirror: bool = True
    handler: bool = True                     # a handler's legs stand near the dog (a distractor)
    crop_size: int = 256
    test_dogs: tuple[str, ...] = ()
    test_actions: tuple[str, ...] = ()
    seed: int = 0
    # other people's rigged meshes (docs/external_meshes.md); off by default, and absent or empty they
    # leave the config's hash unchanged (`config_hash`)
    external_meshes: tuple[str, ...] = ()    # .glb paths (as captures: relative to the working folder)
    external_clips: bool = False             # also each file's own clips, once each per file
    external_withers: tuple[float, ...] = ()  # (min, max) m, a random size per unit; empty: EXTERNAL_WITHERS
    # also store the crop of the depth before the mask cut (`depth_full`: floor, walls, props, the handler's
    # legs), for a depth-only input and for mask degradations that take real neighbouring readings; off by
    # default, and off it leaves the config's hash unchanged
    keep_unmasked: bool = False
    # a coat on our own dogs (not the external meshes): each unit draws a fur length log-uniformly from
    # [min, max] m (body.coat); empty: none, and the config's hash unchanged
    coat_m: tuple[float, ...] = ()
    # a brush of a tail on half our own dogs' units (seeded): fur BRUSH x withers height long along the tail
    # (body.coat.brushed; BRUSH drawn uniformly from [min, max], e.g. [0.06, 0.16]) on a long tail hanging
    # low (carriage -70..20 degrees, length >= 0.8 x withers); empty: none, and the config's hash unchanged
    tail_brush: tuple[float, ...] = ()
    # the brushed tails' carriage, [min, max] degrees above horizontal within -80..80 (the root angle,
    # body.params): e.g. [-70, 80] for tails hanging, level and standing up; empty: -70..20, hash unchanged
    tail_brush_carriage: tuple[float, ...] = ()
    # sensor variety: each unit draws its sensor (intrinsics) from `sensors` and its noise model from
    # `noises` (seeded); empty: `sensor` and `noise` for every unit, and the config's hash unchanged
    sensors: tuple[str, ...] = ()
    noises: tuple[str, ...] = ()
    # each leg of our own motions (generated and retargeted; not the external files' own clips) moves by its
    # own smooth random change of up to this many radians at the hip / shoulder, elbow / stifle, carpus /
    # hock, within the anatomical ranges (`motion.poseset.jitter_legs`), so that no leg's place follows from
    # the gait's pattern; 0: none, and the config's hash unchanged
    leg_jitter: float = 0.0
    # the procedural dogs' generator (presets and random dogs; not the external meshes): 1 the dogs of the
    # training data in use, 2 the revised anatomy of docs/anatomy.md; 1 leaves the config's hash unchanged
    anatomy: int = 1
    note: str = ""                           # free text for people; not part of the hash

    @staticmethod
    def from_file(path: str | Path) -> "DatasetConfig":
        path = Path(path)
        if not path.is_file():
            raise InputError(f"dataset config '{path}' not found")
        try:
            d = json.loads(path.read_text())
        except (json.JSONDecodeError, UnicodeDecodeError) as e:
            raise InputError(f"dataset config '{path}' is not valid JSON ({e})") from None
        known = set(DatasetConfig.__dataclass_fields__)
        unknown = sorted(set(d) - known)
        if unknown:
            raise InputError(f"dataset config: unknown key(s) {unknown}; valid: {sorted(known)}")
        for k in ("dogs", "actions", "captures", "test_dogs", "test_actions", "camera_distance", "camera_elevation",
                  "external_meshes", "external_withers", "coat_m", "tail_brush", "tail_brush_carriage", "sensors",
                  "noises"):
            if k in d:
                d[k] = tuple(d[k])
        cfg = DatasetConfig(**d)
        return cfg.validate()

    def validate(self) -> "DatasetConfig":
        for a in self.actions:
            if a not in ACTIONS:
                raise InputError(f"dataset config: unknown action '{a}'; choose from {', '.join(ACTIONS)}")
        for sensor in (self.sensor,) + self.sensors:
            if sensor not in SENSORS:
                raise InputError(f"dataset config: unknown sensor '{sensor}'; choose from {', '.join(SENSORS)}")
        for noise in (self.noise,) + self.noises:
            if noise not in NOISE_MODELS:
                raise InputError(f"dataset config: noise must be one of {', '.join(NOISE_MODELS)} (got '{noise}')")
        if not 1 <= self.cameras <= 64 or self.frame_step < 1 or self.crop_size < 32:
            raise InputError("dataset config: need 1..64 cameras, frame_step >= 1, crop_size >= 32")
        if isinstance(self.anatomy, bool) or self.anatomy not in ANATOMY_VERSIONS:
            raise InputError(f"dataset config: anatomy must be 1 (the dogs of the training data in use) or 2 "
                             f"(revised, docs/anatomy.md), got {self.anatomy!r}")
        for name in self.dogs:
            load_params(name, self.anatomy)
        for path in self.captures:
            if not Path(path).is_file():
                raise InputError(f"dataset config: capture file '{path}' not found")
        for path in self.external_meshes:
            if not Path(path).is_file():
                raise InputError(f"dataset config: external mesh '{path}' not found")
            _external_clip_names(path)               # a file we cannot read or rig: InputError now
        if self.external_withers and not (len(self.external_withers) == 2
                                          and 0.1 <= self.external_withers[0] <= self.external_withers[1] <= 1.5):
            raise InputError(f"dataset config: external_withers must be [min, max] metres within 0.1..1.5, "
                             f"got {list(self.external_withers)}")
        if self.coat_m and not (len(self.coat_m) == 2 and 0 < self.coat_m[0] <= self.coat_m[1] <= 0.15):
            raise InputError(f"dataset config: coat_m must be [min, max] metres within 0..0.15, e.g. [0.003, 0.04]; "
                             f"got {list(self.coat_m)}")
        if self.tail_brush and not (len(self.tail_brush) == 2 and 0 < self.tail_brush[0] <= self.tail_brush[1] <= 0.4):
            raise InputError(f"dataset config: tail_brush must be [min, max] x withers height within 0..0.4, e.g. "
                             f"[0.06, 0.16]; got {list(self.tail_brush)}")
        c = self.tail_brush_carriage
        if c and not (len(c) == 2 and -80 <= c[0] <= c[1] <= 80):
            raise InputError(f"dataset config: tail_brush_carriage must be [min, max] degrees within -80..80, e.g. "
                             f"[-70, 80]; got {list(c)}")
        if c and not self.tail_brush:
            raise InputError("dataset config: tail_brush_carriage without tail_brush does nothing: give tail_brush "
                             "too (e.g. [0.06, 0.16]) or leave tail_brush_carriage out")
        if isinstance(self.leg_jitter, bool) or not isinstance(self.leg_jitter, (int, float)) \
                or not 0 <= self.leg_jitter <= 1.5:
            raise InputError(f"dataset config: leg_jitter must be radians within 0..1.5, e.g. 0.8; got {self.leg_jitter!r}")
        return self

    def units(self) -> list[tuple[str, str, bool]]:
        """Every (dog, action, mirrored) shard, in a fixed order."""
        dogs = list(self.dogs) + [f"random:{i}" for i in range(self.random_dog_start,
                                                                  self.random_dog_start + self.random_dogs)]
        dogs += [f"{EXTERNAL}{p}" for p in self.external_meshes]
        motions = list(self.actions) + [f"capture:{c}" for c in self.captures]
        mirrors = (False, True) if self.mirror else (False,)
        # an external file's own clips: once each, after every other unit (so the units before keep their places)
        clips = [(f"{EXTERNAL}{p}", f"{CLIP}{c}", m) for p in (self.external_meshes if self.external_clips else ())
                 for c in _external_clip_names(p) for m in mirrors]
        if not 0 < self.motions_per_dog < len(motions):
            return [(d, a, m) for d in dogs for a in motions for m in mirrors] + clips
        # dog i takes the next k motions of a fixed round-robin, so every motion is used about equally often
        k, n = self.motions_per_dog, len(motions)
        return [(d, motions[(i * k + j) % n], m) for i, d in enumerate(dogs) for j in range(k) for m in mirrors] + clips


def rig(cfg: DatasetConfig, target: np.ndarray, heading: float, unit_seed: int):
    """Camera poses around a motion: random azimuth, elevation and distance per camera (seeded)."""
    rng = np.random.default_rng([cfg.seed, unit_seed, 7])
    poses = []
    for k in range(cfg.cameras):
        az = 360.0 * (k + rng.uniform()) / cfg.cameras                      # spread all round
        el = rng.uniform(*cfg.camera_elevation)
        dist = rng.uniform(*cfg.camera_distance)
        jitter = rng.normal(0, 0.1, 3) * [1, 0.3, 1]
        poses.append(orbit_pose(target + jitter, heading, az, el, dist))
    return poses


def handler_legs(root_path: np.ndarray, rng: np.random.Generator) -> tuple:
    """Two leg-like boxes (0.12 x 0.85 x 0.14 m, 0.22 m apart) beside a random point of the path."""
    from ..motion.generate import Box
    p = root_path[rng.integers(len(root_path))]
    side = rng.choice([-1.0, 1.0]) * rng.uniform(0.45, 0.9)
    x, z = p[0] + side, p[2] + rng.uniform(-0.3, 0.3)
    return tuple(Box((x + dx, 0.425, z), (0.12, 0.85, 0.14)) for dx in (-0.11, 0.11))


def _dog_params(name: str, anatomy: int = 1):
    if name.startswith("random:"):
        return random_params(int(name.split(":")[1]), anatomy=anatomy)
    return load_params(name, anatomy)


@functools.lru_cache(maxsize=4)
def _cached_dog(name: str, anatomy: int = 1):
    """make_dog (~1 s; anatomy 2 ~2 s) once per dog and process: a worker's next shard is often the same
    dog's next motion (units are dog-major). The Dog is only read."""
    return make_dog(_dog_params(name, anatomy), anatomy=anatomy)


EXTERNAL, CLIP = "external:", "clip:"        # unit prefixes: an external mesh (its path), one of its clips
EXTERNAL_WITHERS = (0.25, 0.75)              # m: the external dogs' size range when the config gives none


@functools.lru_cache(maxsize=32)
def _external_clip_names(path: str) -> tuple[str, ...]:
    """The clips of an external mesh, by the short name where it is unique ("AnimalArmature|Walk" -> "Walk");
    an unreadable file or unknown rig -> InputError."""
    from ..io.glb_skinned import clip_names, read_glb
    from ..motion.external_rigs import detect_rig
    asset = read_glb(path)
    detect_rig(asset)
    full = clip_names(asset)
    short = [c.rsplit("|", 1)[-1] for c in full]
    return tuple(s if short.count(s) == 1 else c for s, c in zip(short, full))


def _external_dog(cfg: "DatasetConfig", dog_name: str, index: int):
    """(binding at the reference size, the unit's Dog at its random withers height, scale factor)."""
    from ..motion.external_bind import REFERENCE_WITHERS, load_external, scale_dog
    ext = load_external(dog_name[len(EXTERNAL):])
    lo, hi = cfg.external_withers or EXTERNAL_WITHERS
    withers = float(np.random.default_rng([cfg.seed, index, 13]).uniform(lo, hi))
    scale = withers / REFERENCE_WITHERS
    return ext, scale_dog(ext.dog, scale), scale


#: fields added after datasets were made: at these values they are left out of the hash, so older
#: configs and shards keep theirs
_HASH_DEFAULTS = {"external_meshes": [], "external_clips": False, "external_withers": [], "keep_unmasked": False,
                  "coat_m": [], "tail_brush": [], "tail_brush_carriage": [], "sensors": [], "noises": [], "anatomy": 1,
                  "leg_jitter": 0}
_NOT_HASHED = ("note",)


def config_hash(cfg_dict: dict) -> str:
    """A short hash of a dataset config (as `DatasetConfig.__dict__`, or the JSON a shard stores): equal
    configs give equal hashes (key order, tuples or lists, 2 or 2.0 do not matter). The fields in
    _HASH_DEFAULTS count only when set, and `note` never."""
    def canon(v):
        if isinstance(v, (list, tuple)):
            return [canon(x) for x in v]
        if isinstance(v, float) and v.is_integer():
            return int(v)
        return v
    items = {k: canon(v) for k, v in cfg_dict.items()
             if k not in _NOT_HASHED and not (k in _HASH_DEFAULTS and canon(v) == _HASH_DEFAULTS[k])}
    text = json.dumps(items, sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def _shard_hash(attrs) -> str | None:
    """The config hash of a shard: its own attribute, or (shards from before the attribute) computed from
    the config it stores."""
    if "config_hash" in attrs:
        return str(attrs["config_hash"])
    try:
        return config_hash(json.loads(attrs["config"]))
    except (KeyError, ValueError, TypeError):
        return None


# ---------------------------------------------------------------- worker processes

@contextlib.contextmanager
def one_blas_thread():
    """numpy's BLAS (OpenBLAS) limited to one thread while rendering a shard. The IK's many small batched
    products and solves run 6-13x slower with OpenBLAS's own threads, worse with several workers
    (measured: 1.4 s instead of 9-19 s per 2-s motion on 2 cores). threadpoolctl when present, else the
    OpenBLAS call through ctypes; a no-op where neither works."""
    try:
        from threadpoolctl import threadpool_limits
    except ImportError:
        threadpool_limits = None
    if threadpool_limits is not None:
        with threadpool_limits(1):
            yield
        return
    restore = []
    for get, set_ in _openblas_calls():
        try:
            restore.append((set_, int(get())))
            set_(1)
        except (OSError, ValueError):
            pass
    try:
        yield
    finally:
        for set_, n in restore:
            set_(n)


@functools.lru_cache(maxsize=1)
def _openblas_calls() -> tuple:
    """(get, set) num-threads functions of the OpenBLAS copies numpy and scipy load (ctypes)."""
    import ctypes
    import glob
    calls = []
    for mod in ("numpy", "scipy"):
        try:
            base = Path(__import__(mod).__file__).parent
        except ImportError:
            continue
        for lib in glob.glob(str(base.parent / f"{mod}.libs" / "*openblas*")) + glob.glob(str(base / ".dylibs" / "*openblas*")):
            try:
                h = ctypes.CDLL(lib)
            except OSError:
                continue
            for prefix in ("scipy_openblas", "openblas"):
                for suffix in ("64_", ""):
                    get = getattr(h, f"{prefix}_get_num_threads{suffix}", None)
                    set_ = getattr(h, f"{prefix}_set_num_threads{suffix}", None)
                    if get is not None and set_ is not None:
                        calls.append((get, set_))
                        break
                else:
                    continue
                break
    return tuple(calls)


def _die_with_parent(parent: int):
    """ProcessPoolExecutor initializer: end this worker when the process that started it is gone (a kill -9
    of `rgbddog dataset generate` would otherwise leave workers rendering, then waiting forever). Linux:
    prctl(PR_SET_PDEATHSIG, SIGKILL) through ctypes, at once; everywhere, a daemon thread that checks
    os.getppid() each second (the parent's death re-parents us) and exits. A killed worker leaves at most
    its shard's temporary file, which the next run removes (its pid is dead). `parent`: the starting
    process's pid (passed in, so a parent that died before this runs is noticed too)."""
    if sys.platform.startswith("linux"):
        try:
            import ctypes
            import signal
            libc = ctypes.CDLL(None, use_errno=True)
            libc.prctl(1, int(signal.SIGKILL), 0, 0, 0)        # PR_SET_PDEATHSIG = 1
        except (OSError, AttributeError):
            pass
    if os.getppid() != parent:       # the parent died before prctl took effect
        os._exit(1)

    def watch():
        import time
        while True:
            time.sleep(1.0)
            if os.getppid() != parent:
                os._exit(1)
    threading.Thread(target=watch, daemon=True, name="rgbddog-parent-watch").start()


def build_shard(cfg: DatasetConfig, index: int, out_dir: Path) -> Path:
    """Render shard `index` of cfg.units() to out_dir/shard_XXXXX.h5 (atomic); returns its path."""
    with one_blas_thread():
        return _build_shard(cfg, index, out_dir)


def _build_shard(cfg: DatasetConfig, index: int, out_dir: Path) -> Path:
    import h5py

    dog_name, action, mirrored = cfg.units()[index]
    final = Path(out_dir) / f"shard_{index:05d}.h5"
    extra_attrs = {}
    clip_views = None
    if dog_name.startswith(EXTERNAL):
        ext, dog, scale = _external_dog(cfg, dog_name, index)
        extra_attrs["withers"] = scale * ext.withers_height
    else:
        dog = _cached_dog(dog_name, cfg.anatomy)
        brush = 0.0
        if cfg.tail_brush:
            rng_brush = np.random.default_rng([cfg.seed, index, 29])
            if rng_brush.uniform() < 0.5:
                params = dog.params
                brush = float(rng_brush.uniform(*cfg.tail_brush)) * params.withers_height
                carriage = float(rng_brush.uniform(*(cfg.tail_brush_carriage or (-70.0, 20.0))))
                long_tail = replace(params, tail_carriage_deg=carriage,
                                    tail_length_ratio=max(params.tail_length_ratio, float(rng_brush.uniform(0.8, 1.1))))
                dog = make_dog(long_tail.validate(), anatomy=cfg.anatomy)
                extra_attrs["tail_brush_m"] = brush
                extra_attrs["tail_carriage_deg"] = carriage
        if cfg.coat_m:
            from ..body.coat import coated
            rng_coat = np.random.default_rng([cfg.seed, index, 23])
            length = float(np.exp(rng_coat.uniform(np.log(cfg.coat_m[0]), np.log(cfg.coat_m[1]))))
            dog = coated(dog, length, rng_coat)
            extra_attrs["coat_m"] = length
        if brush > 0:
            from ..body.coat import brushed
            dog = brushed(dog, brush, np.random.default_rng([cfg.seed, index, 31]))
    if action.startswith(CLIP):
        # the file's own clip, its own skinning; our joints found on it per frame (motion.external_bind)
        from ..io.glb_skinned import clip_duration
        from ..motion.external_bind import clip_frames, mirror_frames
        clip = action[len(CLIP):]
        last = int(clip_duration(ext.asset, clip) * 60)
        start = int(np.random.default_rng([cfg.seed, index, 17]).integers(cfg.frame_step))
        frames = np.arange(min(start, last), last + 1, cfg.frame_step)
        verts, joints = clip_frames(ext, clip, frames / 60.0)
        verts, joints = verts * scale, joints * scale
        faces = ext.asset.faces
        if mirrored:
            verts, joints = mirror_frames(verts, joints)
            faces = faces[:, ::-1]
        root_path = joints[:, 0]
        props = ()
        clip_views = (verts, faces, joints)
    elif action.startswith("capture:"):
        from ..motion.mocap import load_joint_positions
        from ..motion.retarget import retarget_capture
        positions = load_joint_positions(action[len("capture:"):])
        if cfg.capture_seconds > 0:       # a window: cheaper to retarget, and different per dog
            n = int(cfg.capture_seconds * 60)
            start = np.random.default_rng([cfg.seed, index, 5]).integers(max(1, len(positions) - n + 1))
            positions = positions[start:start + n]
        motion, _, _ = retarget_capture(positions, dog)
        props = ()
        clip = Path(action[len("capture:"):]).name.replace("_joint_pos.txt", "")
    else:
        motion, props = generate(dog, ActionSpec(action, cfg.seconds, seed=cfg.seed + index))
        clip = action
    if clip_views is None:
        if cfg.leg_jitter > 0:
            from ..motion.poseset import jitter_legs
            motion = jitter_legs(motion, dog.neutral_quats, cfg.leg_jitter, np.random.default_rng([cfg.seed, index, 37]))
            extra_attrs["leg_jitter"] = cfg.leg_jitter
        if mirrored:
            motion = mirror_motion(motion)
            props = tuple(type(b)((-b.centre[0], b.centre[1], b.centre[2]), b.size) for b in props)
            if dog_name.startswith(EXTERNAL):      # not symmetric: its own mirror image (mirror_motion's offsets)
                from ..motion.external_bind import mirror_dog
                dog = mirror_dog(dog)
        root_path = motion.root_pos
        frames = np.arange(0, motion.num_frames, cfg.frame_step)
    if cfg.handler:
        props = props + handler_legs(root_path, np.random.default_rng([cfg.seed, index, 3]))
    rng_sensor = np.random.default_rng([cfg.seed, index, 29])
    cam: Intrinsics = SENSORS[cfg.sensors[rng_sensor.integers(len(cfg.sensors))] if cfg.sensors else cfg.sensor]
    noise = cfg.noises[rng_sensor.integers(len(cfg.noises))] if cfg.noises else cfg.noise
    if cfg.noises:
        extra_attrs["noise"] = noise
    poses = rig(cfg, root_path.mean(0), 0.0, index)         # generated motions start facing +z
    rng = np.random.default_rng([cfg.seed, index, 11])      # one stream for the shard's noise, in render order
    S = cfg.crop_size
    buf = {k: [] for k in ("depth", "mask", "crop", "j256", "joints_cam", "uv", "R", "t", "frame", "camera")}
    if cfg.keep_unmasked:
        buf["depth_full"] = []
    if clip_views is None:
        views = render_views(dog, motion, frames, cam, poses, props, noise, noise_rng=lambda f, c: rng,
                             only_in_view=True)
    else:
        verts, faces, joints = clip_views
        views = render_posed(zip(frames, verts, joints), faces, cam, poses, props, noise,
                             noise_rng=lambda f, c: rng, only_in_view=True)
    for v in views:
        tf = crop_transform(v.mask, S)
        crop_d, crop_m, crop_full = crop_depth_and_mask(v.depth, v.mask, tf, unmasked=True)
        R, t = poses[v.camera]
        to_mm = lambda d: np.clip(np.round(d * 1000), 0, 65535).astype(np.uint16)
        buf["depth"].append(to_mm(crop_d))
        if cfg.keep_unmasked:
            buf["depth_full"].append(to_mm(crop_full))
        buf["mask"].append(crop_m)
        buf["crop"].append([tf.a, tf.bx, tf.by])
        buf["j256"].append(normalise_joints(v.uv, v.joints_cam[:, 2], tf))
        buf["joints_cam"].append(v.joints_cam)
        buf["uv"].append(v.uv)
        buf["R"].append(R)
        buf["t"].append(t)
        buf["frame"].append(v.frame)
        buf["camera"].append(v.camera)
    split = "test" if (dog_name in cfg.test_dogs or clip in cfg.test_actions
                       or (dog_name.startswith(EXTERNAL) and Path(dog_name[len(EXTERNAL):]).stem in cfg.test_dogs)) \
        else "train"
    tmp = final.with_name(temp_name(final.name))
    final.parent.mkdir(parents=True, exist_ok=True)
    n = len(buf["frame"])
    try:
        with h5py.File(tmp, "w") as h:
            opts = dict(compression="gzip", compression_opts=4, chunks=True) if n else {}
            for key, vals in buf.items():
                arr = np.asarray(vals)
                if n == 0:
                    arr = np.zeros((0,) + {"depth": (S, S), "depth_full": (S, S), "mask": (S, S), "crop": (3,), "j256": (43, 3),
                                           "joints_cam": (43, 3), "uv": (43, 2), "R": (3, 3), "t": (3,)}.get(key, ()))
                h.create_dataset(key, data=arr, **(opts if arr.ndim > 1 else {}))
            h.attrs.update(format=FORMAT, dog=dog_name, action=action, mirrored=bool(mirrored), split=split,
                           samples=n, intrinsics=json.dumps(cam.__dict__), config=json.dumps(cfg.__dict__, default=list),
                           config_hash=config_hash(cfg.__dict__), **extra_attrs)
        os.replace(tmp, final)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return final


def crop_depth_and_mask(depth: np.ndarray, mask: np.ndarray, tf, unmasked: bool = False) -> tuple[np.ndarray, ...]:
    """`targets.crop_image` of the depth and of the mask in one go, equal to
    (crop_image(depth, mask, tf), crop_image(mask.astype(float), mask, tf) > 0): the crop map is
    axis-aligned, so the source column depends only on the output column and the row only on the row
    (two 1-D index vectors instead of an (S*S, 2) inverse map, twice). With `unmasked`, also the crop of
    the whole depth (0 outside the image), the same pixels without the mask cut."""
    S = tf.size
    g = np.arange(S, dtype=np.float64)
    u = np.round((g - tf.bx) / tf.a).astype(np.int64)           # same arithmetic as CropTransform.inverse
    v = np.round((g - tf.by) / tf.a).astype(np.int64)
    ok_u = (u >= 0) & (u < depth.shape[1])
    ok_v = (v >= 0) & (v < depth.shape[0])
    uu, vv = np.where(ok_u, u, 0), np.where(ok_v, v, 0)
    inside = ok_v[:, None] & ok_u[None, :]
    m = mask[vv[:, None], uu[None, :]] & inside
    full = np.where(inside, depth[vv[:, None], uu[None, :]], 0.0)
    d = np.where(m, full, 0.0)
    return (d, m, full) if unmasked else (d, m)


def temp_name(final_name: str, pid: int | None = None, host: str | None = None) -> str:
    """The temporary name a writer of `final_name` uses: the pid and host of the writer are in it, so a
    starting run can tell a live writer's file from a killed one's (`_stale_temp`)."""
    return f".{final_name}.{os.getpid() if pid is None else pid}.{socket.gethostname() if host is None else host}.tmp"


_TEMP = re.compile(r"^\.shard_(\d+)\.h5\.(\d+)(?:\.(.+))?\.tmp$")




def _stale_temp(name: str, ours: set[int]) -> bool:
    """A shard temp file to remove: its writer ran on this host and is dead, or it ran on another host
    (whose pids we cannot check) and the shard is one this run builds. A live writer's file stays."""
    m = _TEMP.match(name)
    if not m:
        return False
    index, pid, host = int(m.group(1)), int(m.group(2)), m.group(3)
    if host is None or host == socket.gethostname():     # no host: an older version's name, written here
        return not pid_alive(pid)
    return index in ours


def _shard_state(path: Path, want_hash: str) -> str:
    """'missing', 'broken' (unreadable or incomplete), 'other' (finished, another config) or 'ok'."""
    import h5py
    if not path.exists():
        return "missing"
    try:
        with h5py.File(path, "r") as h:
            if h.attrs.get("format") != FORMAT or h["frame"].shape[0] != int(h.attrs["samples"]):
                return "broken"
            return "ok" if _shard_hash(h.attrs) == want_hash else "other"
    except (OSError, KeyError, ValueError):
        return "broken"


def shard_ok(path: Path, want_hash: str | None = None) -> bool:
    """A finished shard: it opens, has our format and as many samples as it says (and, given
    `want_hash`, was made with that config)."""
    import h5py
    try:
        with h5py.File(path, "r") as h:
            ok = h.attrs.get("format") == FORMAT and h["frame"].shape[0] == int(h.attrs["samples"])
            return ok and (want_hash is None or _shard_hash(h.attrs) == want_hash)
    except (OSError, KeyError, ValueError):
        return False


def pending_shards(out_dir: Path, indices, want_hash: str | None = None) -> list[int]:
    """The shard indices that have no finished, verified file (of config `want_hash`) in out_dir yet."""
    return [i for i in indices if not shard_ok(Path(out_dir) / f"shard_{i:05d}.h5", want_hash)]


def select_shards(total: int, shard_spec: str | None) -> list[int]:
    """'--shard i/N': this process's share of the shards (index % N == i); None: all."""
    if not shard_spec:
        return list(range(total))
    try:
        i, n = (int(x) for x in shard_spec.split("/"))
    except ValueError:
        raise InputError(f"--shard '{shard_spec}' must be i/N, e.g. 0/4") from None
    if not (n >= 1 and 0 <= i < n):
        raise InputError(f"--shard {shard_spec}: need 0 <= i < N")
    return [k for k in range(total) if k % n == i]


def prepare_out(cfg: DatasetConfig, out_dir: Path, shards: list[int], overwrite: bool = False) -> list[int]:
    """Before building into out_dir: refuse (InputError) a folder made with another config unless
    `overwrite`, then remove what is stale, write config.json and return the shards still to build.

    The config's hash (`config_hash`) is in config.json and in every shard. Another config's config.json
    or finished shard is refused without `overwrite`; with it, the other config's shards are rebuilt (and
    shard files past the new config's count removed); finished shards of this config are kept either way,
    so an interrupted --overwrite run resumes. Temporary files of dead writers, or of another host's
    writer of a shard this run builds, are removed (a live writer's stay: `_stale_temp`)."""
    out_dir = Path(out_dir)
    if out_dir.exists() and not out_dir.is_dir():
        raise InputError(f"--out '{out_dir}' is a file, not a folder: choose a folder name")
    want = config_hash(cfg.__dict__)
    cfg_file = out_dir / "config.json"
    other = None
    if cfg_file.is_file():
        try:
            old = json.loads(cfg_file.read_text())
            old_hash = str(old.pop("config_hash", "")) or config_hash(old)
        except (ValueError, OSError, AttributeError):
            old_hash = "unreadable"
        if old_hash != want:
            other = f"config.json (hash {old_hash})"
    states = {i: _shard_state(out_dir / f"shard_{i:05d}.h5", want) for i in shards}
    others = [i for i, st in states.items() if st == "other"]
    if others and other is None:
        other = f"shard_{others[0]:05d}.h5"
    if other and not overwrite:
        raise InputError(f"--out '{out_dir}' holds a dataset made with another config ({other}; this config's "
                         f"hash is {want}): pass --overwrite to rebuild it with this config, or choose a new --out")
    out_dir.mkdir(parents=True, exist_ok=True)
    if overwrite:
        total = len(cfg.units())
        for p in out_dir.glob("shard_*.h5"):           # shards the new config does not have
            m = re.fullmatch(r"shard_(\d+)\.h5", p.name)
            if m and int(m.group(1)) >= total:
                p.unlink(missing_ok=True)
    text = json.dumps(cfg.__dict__ | {"config_hash": want}, indent=2, default=list) + "\n"
    if not cfg_file.is_file() or cfg_file.read_text() != text:
        atomic_write_text(cfg_file, text)
    ours = set(shards)
    for tmp in out_dir.glob(".shard_*.tmp"):             # a killed run's half-written shard
        if _stale_temp(tmp.name, ours):
            tmp.unlink(missing_ok=True)
    return [i for i, st in states.items() if st != "ok"]


def generate_dataset(cfg: DatasetConfig, out_dir: Path, shards: list[int], workers: int = 1, progress=None,
                     overwrite: bool = False) -> dict:
    """Build the shards that are not already finished (resumable; `prepare_out` for a folder made with
    another config). Returns counts."""
    out_dir = Path(out_dir)
    todo = prepare_out(cfg, out_dir, shards, overwrite)
    done = len(shards) - len(todo)
    if workers <= 1:
        for k, i in enumerate(todo):
            build_shard(cfg, i, out_dir)
            if progress:
                progress(k + 1, len(todo))
    else:
        from concurrent.futures import ProcessPoolExecutor, as_completed
        with ProcessPoolExecutor(workers, initializer=_die_with_parent,
                                 initargs=(os.getpid(),)) as ex:
            futures = [ex.submit(build_shard, cfg, i, out_dir) for i in todo]
            for k, fut in enumerate(as_completed(futures)):
                fut.result()
                if progress:
                    progress(k + 1, len(todo))
    return {"shards": len(shards), "skipped_finished": done, "built": len(todo)}


def load_sample(out_dir: Path, index: int) -> dict:
    """Sample `index` counted over the shards in order: arrays and the shard's attributes."""
    import h5py
    for path in sorted(Path(out_dir).glob("shard_*.h5")):
        with h5py.File(path, "r") as h:
            n = h["frame"].shape[0]
            if index < n:
                return {k: h[k][index] for k in h.keys()} | dict(h.attrs)
            index -= n
    raise InputError(f"sample index out of range: the dataset in '{out_dir}' has fewer samples")



def load_split(out_dir: Path, split: str | None = None, every: int = 1, offset: int = 0,
               unmasked: bool = False) -> dict[str, np.ndarray]:
    """Every finished shard of a dataset (optionally one split, every k-th shard) as arrays in memory:
    depth (N, S, S) uint16 mm, mask (N, S, S) bool, crop (N, 3), joints_cam (N, 43, 3) m, uv (N, 43, 2),
    intrinsics (N, 4) fx fy cx cy, frame (N,), camera (N,), shard (N,) numbers, dog (N,) and motion (N,) names;
    with `unmasked`, also depth_full (N, S, S) uint16 mm (a dataset built with keep_unmasked; else InputError)."""
    import h5py
    paths = [p for p in sorted(Path(out_dir).glob("shard_*.h5")) if shard_ok(p)][offset::every]
    arrays = ("depth", "mask", "crop", "joints_cam", "uv", "frame", "camera") + (("depth_full",) if unmasked else ())
    parts = {k: [] for k in arrays + ("intrinsics", "shard", "dog", "motion")}
    for path in paths:
        with h5py.File(path, "r") as h:
            n = int(h.attrs["samples"])
            if n == 0 or (split and h.attrs["split"] != split):
                continue
            if unmasked and "depth_full" not in h:
                raise InputError(f"'{path}' keeps no crops before the mask cut (depth_full): generate the dataset "
                                 "with \"keep_unmasked\": true in its config")
            for k in arrays:
                parts[k].append(h[k][:])
            cam = json.loads(h.attrs["intrinsics"])
            parts["intrinsics"].append(np.tile([cam["fx"], cam["fy"], cam["cx"], cam["cy"]], (n, 1)))
            parts["shard"].append(np.full(n, int(path.stem.split("_")[1])))
            parts["dog"].append(np.full(n, h.attrs["dog"]))
            parts["motion"].append(np.full(n, Path(str(h.attrs["action"])).name.replace("_joint_pos.txt", "")))
    if not parts["depth"]:
        raise InputError(f"no finished shards{f' in split {split!r}' if split else ''} in '{out_dir}': "
                         "run 'rgbddog dataset generate' first")
    return {k: np.concatenate(v) for k, v in parts.items()}
