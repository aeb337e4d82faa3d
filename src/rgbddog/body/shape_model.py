"""PCA shape model over dogs: common-pose mesh, bone offsets and neutral rotations.

As in the paper (Sec. 4.2) and DynaDog/SMAL, one vector per dog holds its mesh
in the common pose (shared topology), its bone offsets and the rotations that
take the common pose to its neutral stance (as axis-angle). Each block is
scaled so that it carries the same total variance across the training dogs,
so the 15k mesh numbers do not drown the 129 bone numbers.

Coefficients are in units of each component's standard deviation.
Saved as a plain .npz (arrays and a JSON string, never pickles).
"""
from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.optimize import least_squares

from ..errors import InputError
from ..files import atomic_savez
from .dog import Dog
from .mesh import limit_influences
from .rotations import axis_angle_to_quat, quat_to_axis_angle
from .skeleton import NUM_JOINTS

FORMAT = "rgbddog-shape-model-v1"


class ShapeModelError(InputError):
    """A shape-model file that is missing, of another format or another topology."""


def _dog_vector(dog: Dog) -> list[np.ndarray]:
    return [dog.vertices_common.ravel(), dog.offsets.ravel(), quat_to_axis_angle(dog.neutral_quats).ravel()]


@dataclass(frozen=True)
class ShapeModel:
    """mean (D,), components (K, D) unit rows, stddevs (K,), block scales (3,)."""
    mean: np.ndarray
    components: np.ndarray
    stddevs: np.ndarray
    block_scales: np.ndarray
    faces: np.ndarray
    weights: np.ndarray          # (V, 43) skinning weights shared by model dogs
    dog_names: tuple[str, ...]

    @property
    def num_vertices(self) -> int:
        return len(self.weights)

    def _split(self, x: np.ndarray):
        V = self.num_vertices
        n = [3 * V, 3 * NUM_JOINTS, 3 * NUM_JOINTS]
        a, b = n[0], n[0] + n[1]
        return (x[:a] / self.block_scales[0], x[a:b] / self.block_scales[1], x[b:] / self.block_scales[2])

    def vector(self, coeffs) -> np.ndarray:
        """The model's (scaled) data vector for the given leading coefficients."""
        return self.mean + (self._coeff_vec(coeffs) * self.stddevs) @ self.components

    def offsets(self, coeffs) -> np.ndarray:
        """(43, 3) common-pose bone offsets for coefficients (cheap: no mesh)."""
        V3 = 3 * self.num_vertices
        x = self.mean[V3:V3 + 3 * NUM_JOINTS] + (self._coeff_vec(coeffs) * self.stddevs) @ self.components[:, V3:V3 + 3 * NUM_JOINTS]
        return (x / self.block_scales[1]).reshape(NUM_JOINTS, 3)

    def _coeff_vec(self, coeffs) -> np.ndarray:
        c = np.zeros(len(self.stddevs))
        coeffs = np.asarray(coeffs, dtype=np.float64)
        c[:len(coeffs)] = coeffs
        return c

    def encode(self, dog: Dog) -> np.ndarray:
        """Coefficients (K,) of a dog of the same topology (projection on the components)."""
        x = np.concatenate([b * s for b, s in zip(_dog_vector(dog), self.block_scales)])
        return self.components @ (x - self.mean) / self.stddevs

    def dog(self, coeffs, name: str = "shape_model_dog") -> Dog:
        """The dog for the given (leading) coefficients: mesh, skeleton, stance."""
        verts, offsets, rotvec = self._split(self.vector(coeffs))
        return Dog(name, offsets.reshape(NUM_JOINTS, 3), axis_angle_to_quat(rotvec.reshape(NUM_JOINTS, 3)),
                   verts.reshape(-1, 3), self.faces, self.weights)

    def fit_bone_lengths(self, bone_lengths: np.ndarray, k: int = 4, prior: float = 1e-2) -> np.ndarray:
        """First k coefficients whose skeleton has the given bone lengths.

        bone_lengths (42,) metres, for joints 1..42 (see skeleton.bone_lengths);
        NaN entries are ignored. Residuals are in metres over the mean length:
        long bones, which place most joints, count most (this measured better
        than relative residuals, docs/benchmarks.md). `prior` keeps the
        coefficients (in standard deviations) near the mean.
        """
        target = np.asarray(bone_lengths, dtype=np.float64)
        ok = np.isfinite(target) & (target > 1e-4)
        if ok.sum() < k:
            raise ValueError(f"need at least {k} valid bone lengths, got {int(ok.sum())}")
        norm = target[ok].mean()

        def residual(c):
            lengths = np.linalg.norm(self.offsets(c)[1:], axis=1)
            return np.concatenate([(lengths[ok] - target[ok]) / norm, np.sqrt(prior) * c])

        return least_squares(residual, np.zeros(k), method="lm").x

    def save(self, path: str | Path) -> Path:
        meta = {"format": FORMAT, "dog_names": list(self.dog_names), "num_vertices": self.num_vertices}
        return atomic_savez(path, mean=self.mean, components=self.components, stddevs=self.stddevs,
                            block_scales=self.block_scales, faces=self.faces, weights=self.weights,
                            meta=np.array(json.dumps(meta)))

    @staticmethod
    def load(path: str | Path) -> "ShapeModel":
        """A model saved by `save`; a missing, empty, truncated or foreign file, wrong shapes or dtypes,
        NaN/inf or a file that needs pickle -> a one-line ShapeModelError naming the file and the fix."""
        from ..npz import array, read_npz
        path = Path(path)
        fix = ("build one with 'rgbddog shape-model build --out FILE' (or unset RGBDDOG_SHAPE_MODEL for the "
               "shipped model)")
        try:
            d = read_npz(path, "shape model", fix)
        except InputError as e:
            raise ShapeModelError(str(e)) from None
        where = f"shape model '{path}'"
        try:
            if "meta" not in d or d["meta"].dtype.kind != "U" or d["meta"].ndim != 0:
                raise ShapeModelError(f"'{path}' is not an {FORMAT} file (no 'meta' text)")
            try:
                meta = json.loads(str(d["meta"]))
            except ValueError:
                meta = None
            if not isinstance(meta, dict) or meta.get("format") != FORMAT:
                raise ShapeModelError(f"'{path}' is not an {FORMAT} file")
            names = meta.get("dog_names")
            if not isinstance(names, list) or not all(isinstance(n, str) for n in names):
                raise ShapeModelError(f"{where}: its 'meta' has no list of dog_names")
            weights = array(d, "weights", where, (None, NUM_JOINTS))
            V = len(weights)
            if V < 4 or meta.get("num_vertices", V) != V:
                raise ShapeModelError(f"{where}: {V} vertices in 'weights', meta says {meta.get('num_vertices')}")
            D = 3 * V + 6 * NUM_JOINTS
            mean = array(d, "mean", where, (D,))
            components = array(d, "components", where, (None, D))
            K = len(components)
            stddevs = array(d, "stddevs", where, (K,))
            block_scales = array(d, "block_scales", where, (3,))
            faces = array(d, "faces", where, (None, 3), kind="int")
            if K < 1 or not (stddevs > 0).all() or not (block_scales > 0).all():
                raise ShapeModelError(f"{where}: needs at least one component and stddevs, block_scales > 0")
            if len(faces) < 1 or faces.min() < 0 or faces.max() >= V:
                raise ShapeModelError(f"{where}: 'faces' index vertices outside 0..{V - 1}")
        except InputError as e:
            raise ShapeModelError(f"{e}; {fix}") from None
        return ShapeModel(mean, components, stddevs, block_scales, faces, weights, tuple(names))


def build_shape_model(dogs: list[Dog]) -> ShapeModel:
    """PCA over dogs that share one topology (at most len(dogs) - 1 components)."""
    if len(dogs) < 3:
        raise ValueError("a shape model needs at least 3 dogs")
    faces = dogs[0].faces
    if any(d.faces.shape != faces.shape or not np.array_equal(d.faces, faces) for d in dogs):
        raise ValueError("all dogs must share one mesh topology")
    blocks = [np.stack(b) for b in zip(*(_dog_vector(d) for d in dogs))]
    # equal total variance per block
    scales = np.array([1.0 / np.sqrt(b.var(0).sum() + 1e-12) for b in blocks])
    X = np.concatenate([b * s for b, s in zip(blocks, scales)], axis=1)
    mean = X.mean(0)
    U, S, Vt = np.linalg.svd(X - mean, full_matrices=False)
    K = len(dogs) - 1
    stddevs = S[:K] / np.sqrt(len(dogs) - 1)
    weights = limit_influences(np.mean([d.weights for d in dogs], axis=0))
    return ShapeModel(mean, Vt[:K], stddevs, scales, faces, weights, tuple(d.name for d in dogs))


def shape_model_from_presets(exclude=(), n_random: int = 0, seed: int = 0, progress=None) -> tuple[ShapeModel, int]:
    """`rgbddog shape-model build`: every breed preset but `exclude`, plus `n_random` random dogs (seeds
    seed, seed+1, ...) -> (the model, the number of dogs). progress(done, total) as dogs are built."""
    from .dog import make_dog
    from .params import PRESET_NAMES, preset, random_params
    if n_random < 0:
        raise InputError("--random must be 0 or more")
    unknown = set(exclude) - set(PRESET_NAMES)
    if unknown:
        raise InputError(f"--exclude: unknown preset(s) {', '.join(sorted(unknown))}; see 'rgbddog dog list'")
    specs = [preset(n) for n in PRESET_NAMES if n not in exclude] + [random_params(seed + i) for i in range(n_random)]
    dogs = []
    for p in specs:
        dogs.append(make_dog(p))
        if progress:
            progress(len(dogs), len(specs))
    return build_shape_model(dogs), len(dogs)
