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

Per sample a shard stores: the masked depth crop (uint16 mm, size x size),
the dog mask crop, the crop transform (a, bx, by), J3D256, joints in camera
space (m), their full-image pixels, the camera (intrinsics and pose), and the
frame index; per shard the dog, motion, split and mirrored flag. Heatmaps are
made on the fly from J3D256 (`targets.heatmaps`).
"""
from __future__ import annotations

import json
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..body.dog import make_dog
from ..body.params import load_params, random_params
from ..camera import SENSORS, Intrinsics, orbit_pose
from ..errors import InputError
from ..files import atomic_write_text
from ..motion.generate import ACTIONS, ActionSpec, generate
from ..motion.poseset import mirror_motion
from ..render import NOISE_MODELS
from ..render.frames import render_views
from .targets import crop_image, crop_transform, normalise_joints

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
        for k in ("dogs", "actions", "captures", "test_dogs", "test_actions", "camera_distance", "camera_elevation"):
            if k in d:
                d[k] = tuple(d[k])
        cfg = DatasetConfig(**d)
        return cfg.validate()

    def validate(self) -> "DatasetConfig":
        for a in self.actions:
            if a not in ACTIONS:
                raise InputError(f"dataset config: unknown action '{a}'; choose from {', '.join(ACTIONS)}")
        if self.sensor not in SENSORS:
            raise InputError(f"dataset config: unknown sensor '{self.sensor}'; choose from {', '.join(SENSORS)}")
        if self.noise not in NOISE_MODELS:
            raise InputError(f"dataset config: noise must be one of {', '.join(NOISE_MODELS)}")
        if not 1 <= self.cameras <= 64 or self.frame_step < 1 or self.crop_size < 32:
            raise InputError("dataset config: need 1..64 cameras, frame_step >= 1, crop_size >= 32")
        for name in self.dogs:
            load_params(name)
        for path in self.captures:
            if not Path(path).is_file():
                raise InputError(f"dataset config: capture file '{path}' not found")
        return self

    def units(self) -> list[tuple[str, str, bool]]:
        """Every (dog, action, mirrored) shard, in a fixed order."""
        dogs = list(self.dogs) + [f"random:{i}" for i in range(self.random_dog_start,
                                                                  self.random_dog_start + self.random_dogs)]
        motions = list(self.actions) + [f"capture:{c}" for c in self.captures]
        mirrors = (False, True) if self.mirror else (False,)
        if not 0 < self.motions_per_dog < len(motions):
            return [(d, a, m) for d in dogs for a in motions for m in mirrors]
        # dog i takes the next k motions of a fixed round-robin, so every motion is used about equally often
        k, n = self.motions_per_dog, len(motions)
        return [(d, motions[(i * k + j) % n], m) for i, d in enumerate(dogs) for j in range(k) for m in mirrors]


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


def _dog_params(name: str):
    if name.startswith("random:"):
        return random_params(int(name.split(":")[1]))
    return load_params(name)


def build_shard(cfg: DatasetConfig, index: int, out_dir: Path) -> Path:
    """Render shard `index` of cfg.units() to out_dir/shard_XXXXX.h5 (atomic); returns its path."""
    import h5py

    dog_name, action, mirrored = cfg.units()[index]
    final = Path(out_dir) / f"shard_{index:05d}.h5"
    dog = make_dog(_dog_params(dog_name))
    if action.startswith("capture:"):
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
    if mirrored:
        motion = mirror_motion(motion)
        props = tuple(type(b)((-b.centre[0], b.centre[1], b.centre[2]), b.size) for b in props)
    if cfg.handler:
        props = props + handler_legs(motion.root_pos, np.random.default_rng([cfg.seed, index, 3]))
    cam: Intrinsics = SENSORS[cfg.sensor]
    frames = np.arange(0, motion.num_frames, cfg.frame_step)
    poses = rig(cfg, motion.root_pos.mean(0), 0.0, index)   # generated motions start facing +z
    rng = np.random.default_rng([cfg.seed, index, 11])      # one stream for the shard's noise, in render order
    S = cfg.crop_size
    buf = {k: [] for k in ("depth", "mask", "crop", "j256", "joints_cam", "uv", "R", "t", "frame", "camera")}
    views = render_views(dog, motion, frames, cam, poses, props, cfg.noise, noise_rng=lambda f, c: rng,
                         only_in_view=True)
    for v in views:
        tf = crop_transform(v.mask, S)
        crop_d = crop_image(v.depth, v.mask, tf)
        crop_m = crop_image(v.mask.astype(float), v.mask, tf) > 0
        R, t = poses[v.camera]
        buf["depth"].append(np.clip(np.round(crop_d * 1000), 0, 65535).astype(np.uint16))
        buf["mask"].append(crop_m)
        buf["crop"].append([tf.a, tf.bx, tf.by])
        buf["j256"].append(normalise_joints(v.uv, v.joints_cam[:, 2], tf))
        buf["joints_cam"].append(v.joints_cam)
        buf["uv"].append(v.uv)
        buf["R"].append(R)
        buf["t"].append(t)
        buf["frame"].append(v.frame)
        buf["camera"].append(v.camera)
    split = "test" if (dog_name in cfg.test_dogs or clip in cfg.test_actions) else "train"
    tmp = final.with_name(f".{final.name}.{os.getpid()}.tmp")
    final.parent.mkdir(parents=True, exist_ok=True)
    n = len(buf["frame"])
    with h5py.File(tmp, "w") as h:
        opts = dict(compression="gzip", compression_opts=4, chunks=True) if n else {}
        for key, vals in buf.items():
            arr = np.asarray(vals)
            if n == 0:
                arr = np.zeros((0,) + {"depth": (S, S), "mask": (S, S), "crop": (3,), "j256": (43, 3),
                                       "joints_cam": (43, 3), "uv": (43, 2), "R": (3, 3), "t": (3,)}.get(key, ()))
            h.create_dataset(key, data=arr, **(opts if arr.ndim > 1 else {}))
        h.attrs.update(format=FORMAT, dog=dog_name, action=action, mirrored=bool(mirrored), split=split,
                       samples=n, intrinsics=json.dumps(cam.__dict__), config=json.dumps(cfg.__dict__, default=list))
    os.replace(tmp, final)
    return final


def shard_ok(path: Path) -> bool:
    """A finished shard: it opens, has our format and as many samples as it says."""
    import h5py
    try:
        with h5py.File(path, "r") as h:
            return h.attrs.get("format") == FORMAT and h["frame"].shape[0] == int(h.attrs["samples"])
    except (OSError, KeyError):
        return False


def pending_shards(out_dir: Path, indices) -> list[int]:
    """The shard indices that have no finished, verified file in out_dir yet."""
    return [i for i in indices if not shard_ok(Path(out_dir) / f"shard_{i:05d}.h5")]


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


def generate_dataset(cfg: DatasetConfig, out_dir: Path, shards: list[int], workers: int = 1, progress=None) -> dict:
    """Build the shards that are not already finished (resumable). Returns counts."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    atomic_write_text(out_dir / "config.json", json.dumps(cfg.__dict__, indent=2, default=list) + "\n")
    for stale in out_dir.glob(".shard_*.tmp"):        # a killed run's half-written shard
        stale.unlink()
    todo = pending_shards(out_dir, shards)
    done = len(shards) - len(todo)
    if workers <= 1:
        for k, i in enumerate(todo):
            build_shard(cfg, i, out_dir)
            if progress:
                progress(k + 1, len(todo))
    else:
        from concurrent.futures import ProcessPoolExecutor, as_completed
        with ProcessPoolExecutor(workers) as ex:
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



def load_split(out_dir: Path, split: str | None = None, every: int = 1, offset: int = 0) -> dict[str, np.ndarray]:
    """Every finished shard of a dataset (optionally one split, every k-th shard) as arrays in memory:
    depth (N, S, S) uint16 mm, mask (N, S, S) bool, crop (N, 3), joints_cam (N, 43, 3) m, uv (N, 43, 2),
    intrinsics (N, 4) fx fy cx cy, frame (N,), camera (N,), shard (N,) numbers, dog (N,) and motion (N,) names."""
    import h5py
    paths = [p for p in sorted(Path(out_dir).glob("shard_*.h5")) if shard_ok(p)][offset::every]
    parts = {k: [] for k in ("depth", "mask", "crop", "joints_cam", "uv", "frame", "camera", "intrinsics", "shard",
                             "dog", "motion")}
    for path in paths:
        with h5py.File(path, "r") as h:
            n = int(h.attrs["samples"])
            if n == 0 or (split and h.attrs["split"] != split):
                continue
            for k in ("depth", "mask", "crop", "joints_cam", "uv", "frame", "camera"):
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
