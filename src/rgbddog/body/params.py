"""Interpretable dog shape parameters, breed presets and random dogs; dog specs.

Lengths are metres or ratios to the withers height; angles are degrees in the
JSON (they are read by people) and converted to radians where used.

A dog spec (`--shape`, `--dog`, `rgbddog dog export`) is a preset name, a params JSON or the
shape.json `rgbddog predict` writes with a refinement ({"shape", "coefficients", "bone_lengths_m"}):
with coefficients it is the shape model's dog (`dog_from_spec`), without them its "shape".
"""
from __future__ import annotations

import dataclasses
import json
import math
import re
from dataclasses import dataclass, fields
from pathlib import Path

import numpy as np

from ..errors import InputError


class ParamsError(InputError):
    """A dog-parameter input that is unknown, malformed or out of range."""


# name: (min, max, meaning). Ranges cover toy to giant breeds with margin.
PARAM_SPECS: dict[str, tuple[float, float, str]] = {
    "withers_height": (0.15, 0.95, "ground to top of the shoulders, m"),
    "body_length_ratio": (0.9, 2.2, "point of shoulder to point of buttock / withers height"),
    "leg_length_ratio": (0.25, 0.65, "ground to elbow / withers height (chest depth is the rest)"),
    "chest_width_ratio": (0.2, 0.9, "chest width / withers height"),
    "bulk": (0.7, 1.4, "multiplier of torso girth (lean 0.7 .. heavy 1.4)"),
    "belly_tuck": (0.0, 1.0, "how far the belly rises behind the chest (0 none, 1 sighthound)"),
    "leg_thickness_ratio": (0.05, 0.2, "forearm diameter / withers height"),
    "rear_angulation": (0.0, 1.0, "bend of stifle and hock in the stance"),
    "paw_size_ratio": (0.08, 0.22, "paw length / withers height"),
    "neck_length_ratio": (0.2, 0.7, "neck length / withers height"),
    "neck_thickness_ratio": (0.15, 0.55, "neck diameter / withers height"),
    "neck_angle_deg": (20.0, 70.0, "neck above horizontal, degrees"),
    "skull_length_ratio": (0.12, 0.4, "occiput to stop / withers height"),
    "head_width_ratio": (0.5, 1.3, "skull width / skull length"),
    "muzzle_ratio": (0.1, 1.3, "muzzle length (stop to nose) / skull length"),
    "muzzle_width_ratio": (0.35, 1.0, "muzzle width / skull width"),
    "ear_size_ratio": (0.3, 2.2, "ear length / skull length"),
    "ear_erect": (0.0, 1.0, "ear carriage: 0 hanging (floppy) .. 1 pricked (erect)"),
    "tail_length_ratio": (0.05, 1.3, "tail length / withers height"),
    "tail_thickness_ratio": (0.03, 0.15, "tail root diameter / withers height"),
    "tail_carriage_deg": (-80.0, 80.0, "tail root angle above horizontal, degrees"),
    "tail_curl": (0.0, 1.0, "extra upward bend along the tail (1 curls over the back)"),
}
PARAM_NAMES = tuple(PARAM_SPECS)


@dataclass(frozen=True)
class DogParams:
    """One dog's shape; every field is in `PARAM_SPECS`. See `validate`."""
    name: str
    withers_height: float = 0.55
    body_length_ratio: float = 1.15
    leg_length_ratio: float = 0.5
    chest_width_ratio: float = 0.42
    bulk: float = 1.0
    belly_tuck: float = 0.35
    leg_thickness_ratio: float = 0.11
    rear_angulation: float = 0.5
    paw_size_ratio: float = 0.14
    neck_length_ratio: float = 0.38
    neck_thickness_ratio: float = 0.28
    neck_angle_deg: float = 40.0
    skull_length_ratio: float = 0.2
    head_width_ratio: float = 0.8
    muzzle_ratio: float = 0.85
    muzzle_width_ratio: float = 0.6
    ear_size_ratio: float = 0.8
    ear_erect: float = 0.3
    tail_length_ratio: float = 0.7
    tail_thickness_ratio: float = 0.07
    tail_carriage_deg: float = -20.0
    tail_curl: float = 0.1

    def validate(self) -> "DogParams":
        for name, (lo, hi, meaning) in PARAM_SPECS.items():
            v = getattr(self, name)
            if not isinstance(v, (int, float)) or isinstance(v, bool) or not math.isfinite(v):
                raise ParamsError(f"parameter '{name}' must be a finite number, got {v!r}")
            if not lo <= v <= hi:
                raise ParamsError(f"parameter '{name}' = {v} is out of range [{lo}, {hi}] ({meaning})")
        if not isinstance(self.name, str) or not re.fullmatch(r"[A-Za-z0-9_.-]{1,64}", self.name) or self.name[0] == ".":
            raise ParamsError(f"parameter 'name' = {self.name!r} must be 1-64 letters, digits, '_', '-' or '.' "
                              "(it names the exported files)")
        return self

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)

    def to_vector(self) -> np.ndarray:
        return np.array([getattr(self, n) for n in PARAM_NAMES], dtype=np.float64)


def params_from_dict(d: dict) -> DogParams:
    """Checked construction from a JSON-like dict (missing fields take defaults)."""
    if not isinstance(d, dict):
        raise ParamsError("dog parameters must be a JSON object of name: number")
    known = {f.name for f in fields(DogParams)}
    unknown = sorted(set(d) - known)
    if unknown:
        raise ParamsError(f"unknown dog parameter(s) {unknown}; valid ones: name, {', '.join(PARAM_NAMES)}")
    d = dict(d)
    d.setdefault("name", "dog")
    return DogParams(**d).validate()


# Breed presets, chosen from breed standards' typical heights and proportions.
_PRESET_TABLE = {
    # name: withers, body_len, leg_len, chest_w, bulk, tuck, leg_thick, rear_ang, paw,
    #       neck_len, neck_thick, neck_ang, skull, head_w, muzzle, muzzle_w, ear_size, ear_erect,
    #       tail_len, tail_thick, tail_carriage, tail_curl
    "chihuahua":       (0.20, 1.15, 0.50, 0.50, 0.9, 0.5, 0.11, 0.4, 0.15, 0.40, 0.30, 50, 0.36, 1.05, 0.35, 0.55, 0.95, 1.0, 0.75, 0.08, 25, 0.45),
    "jack_russell":    (0.30, 1.15, 0.50, 0.42, 1.0, 0.4, 0.12, 0.5, 0.15, 0.40, 0.30, 48, 0.25, 0.80, 0.75, 0.60, 0.45, 0.15, 0.35, 0.08, 60, 0.1),
    "dachshund":       (0.22, 2.00, 0.28, 0.55, 1.05, 0.25, 0.13, 0.35, 0.17, 0.55, 0.35, 40, 0.32, 0.65, 1.00, 0.50, 0.85, 0.0, 0.95, 0.09, -10, 0.05),
    "corgi":           (0.28, 1.75, 0.33, 0.58, 1.1, 0.2, 0.14, 0.35, 0.16, 0.45, 0.38, 48, 0.30, 0.85, 0.75, 0.60, 0.75, 1.0, 0.12, 0.10, 0, 0.0),
    "pug":             (0.30, 1.10, 0.45, 0.60, 1.3, 0.15, 0.14, 0.3, 0.13, 0.25, 0.45, 40, 0.33, 1.10, 0.15, 0.95, 0.40, 0.25, 0.25, 0.09, 60, 1.0),
    "beagle":          (0.37, 1.15, 0.48, 0.45, 1.05, 0.3, 0.12, 0.5, 0.15, 0.40, 0.32, 45, 0.24, 0.75, 0.90, 0.55, 1.20, 0.0, 0.60, 0.07, 60, 0.15),
    "basset_hound":    (0.35, 1.80, 0.30, 0.62, 1.2, 0.1, 0.16, 0.3, 0.18, 0.40, 0.40, 35, 0.30, 0.70, 1.00, 0.55, 2.00, 0.0, 0.75, 0.08, 30, 0.1),
    "bulldog":         (0.37, 1.15, 0.40, 0.80, 1.35, 0.15, 0.18, 0.25, 0.15, 0.25, 0.52, 30, 0.33, 1.25, 0.18, 1.00, 0.40, 0.35, 0.12, 0.08, -30, 0.0),
    "whippet":         (0.48, 1.05, 0.58, 0.28, 0.75, 0.95, 0.07, 0.8, 0.12, 0.55, 0.20, 45, 0.22, 0.55, 1.05, 0.45, 0.45, 0.5, 0.90, 0.04, -60, 0.25),
    "greyhound":       (0.72, 1.05, 0.60, 0.27, 0.75, 1.0, 0.065, 0.85, 0.12, 0.55, 0.19, 42, 0.19, 0.55, 1.10, 0.42, 0.40, 0.45, 0.90, 0.035, -70, 0.2),
    "border_collie":   (0.52, 1.15, 0.52, 0.40, 0.95, 0.4, 0.10, 0.55, 0.14, 0.45, 0.30, 45, 0.21, 0.80, 0.90, 0.55, 0.70, 0.6, 0.75, 0.09, -40, 0.2),
    "labrador":        (0.57, 1.12, 0.50, 0.45, 1.1, 0.3, 0.12, 0.5, 0.15, 0.42, 0.32, 45, 0.20, 0.85, 0.90, 0.65, 0.75, 0.1, 0.70, 0.09, -15, 0.05),
    "german_shepherd": (0.62, 1.20, 0.50, 0.40, 1.0, 0.45, 0.11, 1.0, 0.15, 0.45, 0.30, 40, 0.21, 0.75, 0.95, 0.55, 0.85, 1.0, 0.70, 0.09, -55, 0.15),
    "husky":           (0.56, 1.12, 0.52, 0.42, 1.05, 0.35, 0.11, 0.5, 0.14, 0.42, 0.35, 48, 0.21, 0.85, 0.80, 0.55, 0.60, 1.0, 0.62, 0.13, 50, 0.75),
    "boxer":           (0.60, 1.02, 0.52, 0.45, 1.05, 0.5, 0.12, 0.45, 0.14, 0.45, 0.32, 50, 0.22, 0.95, 0.35, 0.85, 0.55, 0.3, 0.15, 0.07, 40, 0.0),
    "dalmatian":       (0.58, 1.10, 0.53, 0.38, 0.95, 0.5, 0.10, 0.55, 0.14, 0.46, 0.28, 45, 0.20, 0.75, 0.95, 0.55, 0.65, 0.05, 0.75, 0.07, -10, 0.2),
    "poodle":          (0.55, 1.00, 0.55, 0.35, 0.9, 0.55, 0.09, 0.55, 0.13, 0.52, 0.26, 55, 0.21, 0.70, 1.00, 0.50, 0.95, 0.0, 0.45, 0.07, 55, 0.1),
    "rottweiler":      (0.64, 1.12, 0.50, 0.52, 1.25, 0.25, 0.14, 0.45, 0.15, 0.40, 0.38, 40, 0.22, 1.00, 0.65, 0.75, 0.55, 0.2, 0.20, 0.08, 20, 0.0),
    "great_dane":      (0.80, 1.05, 0.56, 0.38, 1.0, 0.45, 0.10, 0.55, 0.13, 0.50, 0.28, 50, 0.20, 0.70, 1.00, 0.65, 0.65, 0.2, 0.65, 0.06, -40, 0.1),
    "saint_bernard":   (0.76, 1.15, 0.48, 0.52, 1.35, 0.1, 0.15, 0.4, 0.16, 0.38, 0.42, 40, 0.24, 1.00, 0.55, 0.80, 0.65, 0.05, 0.70, 0.09, -45, 0.1),
}
PRESET_NAMES: tuple[str, ...] = tuple(_PRESET_TABLE)


#: anatomy versions of the generator (docs/anatomy.md): 1 builds the dogs of the training data in use (the
#: default, unchanged); 2 measures like the breed standards (withers behind the shoulder blades, body
#: length on the mesh, neck base, stop and muzzle, limb segments) with the revised presets below
ANATOMY_VERSIONS = (1, 2)

# version 2 presets: the changes of docs/anatomy.md's preset table (breed standards, read on the version-2 dog)
_PRESET_CHANGES_V2: dict[str, dict[str, float]] = {
    "chihuahua": {"body_length_ratio": 1.05},
    "jack_russell": {"body_length_ratio": 1.10, "muzzle_ratio": 0.90},
    "dachshund": {"body_length_ratio": 1.75, "leg_length_ratio": 0.35},
    "corgi": {"muzzle_ratio": 0.60},
    "pug": {"body_length_ratio": 1.00},
    "beagle": {"muzzle_ratio": 1.00},
    "basset_hound": {"muzzle_ratio": 1.05},
    "border_collie": {"body_length_ratio": 1.05, "muzzle_ratio": 1.00},
    "labrador": {"body_length_ratio": 1.05, "muzzle_ratio": 1.00},
    "german_shepherd": {"body_length_ratio": 1.135, "leg_length_ratio": 0.56, "muzzle_ratio": 1.00},
    "husky": {"body_length_ratio": 1.05, "muzzle_ratio": 1.00},
    "boxer": {"body_length_ratio": 1.00, "muzzle_ratio": 0.50},
    "dalmatian": {"body_length_ratio": 1.08, "muzzle_ratio": 1.00},
    "poodle": {"body_length_ratio": 1.05, "muzzle_ratio": 0.90},
    "rottweiler": {"body_length_ratio": 1.11, "tail_carriage_deg": 0.0},
    "great_dane": {"body_length_ratio": 1.02},
    "saint_bernard": {"leg_length_ratio": 0.55},
}


def check_anatomy(anatomy) -> int:
    """The anatomy version as an int (`ANATOMY_VERSIONS`); anything else: a one-line ParamsError."""
    if isinstance(anatomy, bool) or anatomy not in ANATOMY_VERSIONS:
        raise ParamsError(f"anatomy = {anatomy!r} is not an anatomy version; use 1 (the default: the dogs of the "
                          "training data in use) or 2 (revised, docs/anatomy.md)")
    return int(anatomy)


def preset(name: str, anatomy: int = 1) -> DogParams:
    """Parameters of a named breed preset (see `PRESET_NAMES`); anatomy 2: the revised values."""
    key = name.strip().lower().replace("-", "_").replace(" ", "_")
    if key not in _PRESET_TABLE:
        raise ParamsError(f"unknown breed '{name}'; run 'rgbddog dog list' for the {len(PRESET_NAMES)} presets")
    p = DogParams(key, *_PRESET_TABLE[key])
    if check_anatomy(anatomy) == 2:
        p = dataclasses.replace(p, **_PRESET_CHANGES_V2.get(key, {}))
    return p.validate()


def random_params(seed: int, name: str | None = None, anatomy: int = 1) -> DogParams:
    """A new plausible dog: a random blend of three presets, perturbed, at a random size.

    Blending presets keeps proportions that go together (short legs with a
    long back, say); the perturbation (8% of each range) makes it a new dog.
    anatomy 2 blends the version-2 presets (the same draws: a seed picks the same breeds and weights).
    """
    anatomy = check_anatomy(anatomy)
    rng = np.random.default_rng(seed)
    picks = rng.choice(len(PRESET_NAMES), size=3, replace=False)
    w = rng.dirichlet(np.ones(3))
    vec = sum(wi * preset(PRESET_NAMES[i], anatomy).to_vector() for wi, i in zip(w, picks))
    lo = np.array([PARAM_SPECS[n][0] for n in PARAM_NAMES])
    hi = np.array([PARAM_SPECS[n][1] for n in PARAM_NAMES])
    vec = vec + rng.normal(0.0, 0.08, size=vec.shape) * (hi - lo)
    vec[0] = math.exp(rng.uniform(math.log(0.2), math.log(0.85)))  # size: log-uniform, toy to giant
    vec = np.clip(vec, lo, hi)
    values = {n: round(float(v), 4) for n, v in zip(PARAM_NAMES, vec)}
    return DogParams(name or f"random_{seed}", **values).validate()


#: the keys of the shape.json `rgbddog predict` writes (pipeline.run)
SHAPE_FILE_KEYS = ("shape", "coefficients", "bone_lengths_m")


@dataclass(frozen=True)
class EstimatedShape:
    """A shape.json of an estimated dog: coefficients (k,) of the PCA shape model (standard deviations),
    bone_lengths_m (42,) metres or None, the lengths of the dog predict built from them."""
    coefficients: np.ndarray
    bone_lengths_m: np.ndarray | None
    source: str


def _numbers(value, where: str, length: int | None = None) -> np.ndarray:
    """A JSON list of finite numbers -> (n,) float64; a one-line ParamsError otherwise."""
    ok = isinstance(value, list) and value and all(
        isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in value)
    if not ok or (length is not None and len(value) != length):
        n = f"{length} " if length is not None else ""
        raise ParamsError(f"{where} must be a list of {n}finite numbers")
    return np.array(value, dtype=np.float64)


def _shape_file(d: dict, spec: str, nested: bool, anatomy: int = 1) -> "DogParams | EstimatedShape":
    """The dict of a predict shape.json -> its dog spec (see the module doc)."""
    unknown = sorted(set(d) - set(SHAPE_FILE_KEYS))
    if unknown or nested:
        why = f"unknown key(s) {unknown}" if unknown else "its 'shape' is another shape.json"
        raise ParamsError(f"shape file '{spec}': {why}; it holds {', '.join(SHAPE_FILE_KEYS)} as predict writes them")
    coeffs = d.get("coefficients")
    if coeffs is not None:
        lengths = d.get("bone_lengths_m")
        return EstimatedShape(_numbers(coeffs, f"shape file '{spec}': coefficients"),
                              None if lengths is None else _numbers(lengths, f"shape file '{spec}': bone_lengths_m", 42),
                              spec)
    shape = d.get("shape")
    if not isinstance(shape, str) or shape == "estimate":
        raise ParamsError(f"shape file '{spec}' has no coefficients and no preset or params file in 'shape'")
    return _read_spec(shape, nested=True, anatomy=anatomy)


def _read_spec(spec: str, nested: bool = False, anatomy: int = 1) -> "DogParams | EstimatedShape":
    path = Path(spec)
    if not (spec.endswith(".json") or path.is_file()):
        return preset(spec, anatomy)
    if path.is_dir():
        raise ParamsError(f"params file '{spec}' is a folder; give a preset name or a JSON file")
    if not path.is_file():
        raise ParamsError(f"params file '{spec}' not found; give a preset name or an existing JSON file")
    try:
        d = json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError, RecursionError) as e:
        why = "empty" if not path.stat().st_size else f"not valid JSON ({str(e)[:100]})"
        raise ParamsError(f"params file '{spec}' is {why}; write it with 'rgbddog dog random'") from None
    if isinstance(d, dict) and any(k in d for k in SHAPE_FILE_KEYS):
        return _shape_file(d, spec, nested, anatomy)
    try:
        return params_from_dict(d)
    except (TypeError, ParamsError) as e:
        raise ParamsError(f"params file '{spec}': {e}") from None


def read_dog_spec(spec: str, anatomy: int = 1) -> "DogParams | EstimatedShape":
    """A preset name, a params JSON or a predict shape.json -> checked parameters, or the estimated shape
    of a shape.json with coefficients (cheap: nothing is built; `dog_from_spec` builds the dog).
    anatomy: the version whose preset a preset name gives (`preset`)."""
    return _read_spec(str(spec), anatomy=anatomy)


def load_params(spec: str, anatomy: int = 1) -> DogParams:
    """A preset name, the path of a params JSON file or a shape.json of a given dog -> checked parameters
    (a preset name: anatomy version `anatomy`'s preset).
    A shape.json of an estimated dog has no parameters (a one-line ParamsError): use `dog_from_spec`."""
    s = read_dog_spec(spec, anatomy)
    if isinstance(s, EstimatedShape):
        raise ParamsError(f"'{spec}' is an estimated dog (shape-model coefficients), not dog parameters; "
                          "it works where a dog is built from a spec (--shape)")
    return s


def dog_from_spec(spec: str, shape_model=None, name: str = "estimated_dog"):
    """A dog spec (`read_dog_spec`) -> (its Dog, shape coefficients (k,) or None). A shape.json with
    coefficients rebuilds predict's dog from the shape model (path, default the shipped one): the same
    bone lengths as its bone_lengths_m, checked to 0.1 mm (else it was made with another model)."""
    from .dog import make_dog
    s = read_dog_spec(spec)
    if isinstance(s, DogParams):
        return make_dog(s), None
    from ..shipped import shape_model_path
    from .shape_model import ShapeModel
    model = ShapeModel.load(shape_model or shape_model_path())
    if len(s.coefficients) > len(model.stddevs):
        raise ParamsError(f"shape file '{spec}' has {len(s.coefficients)} coefficients; the shape model has "
                          f"{len(model.stddevs)}")
    dog = model.dog(s.coefficients, name)
    if s.bone_lengths_m is not None:
        err = float(np.abs(dog.bone_lengths - s.bone_lengths_m).max())
        if err > 1e-4:
            raise ParamsError(f"shape file '{spec}' does not match the shape model (bones differ by "
                              f"{1e3 * err:.1f} mm): it was estimated with another model")
    return dog, s.coefficients
