"""The dog pose prior: the paper's 9-node H-GPLVM over ear-free joint rotations (supplementary Eq. 2).

Leaves: tail, back-left leg, front-left leg, back-right leg, front-right leg, spine, head;
a legs node over the four legs; the root over tail, legs, spine and head. Each leaf's
data are the unit quaternions (w >= 0) of its joints, and for the front legs the
shoulder translation, from `prior.features.prior_features`, normalised per column.

`build_prior(quats, translations)` takes pose rows (already mirrored and de-duplicated
by the caller, or not), subsamples to at most `max_poses`, fits the model, and returns
a `PosePrior`; `reconstruct_training` gives the model's poses back for a sanity check.
`PriorDecoder` is the differentiable map latents -> local rotations that the fit to
predicted joints (`rgbddog.refine.fit`, paper Eq. 1) optimises through.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from ..body.skeleton import JOINT_NAMES
from .features import PRIOR_JOINTS, PRIOR_TRANSLATIONS, features_to_pose, prior_features
from .gplvm import HGPLVM, Node, rbf

PARTS = {
    "tail": ("tailBase", "tail1", "tail2", "tail3", "tail4", "tail5", "tail6", "tailEnd"),
    "leg_back_left": ("lLeg", "lLowerLeg", "lAnkle", "lFoot", "lToe"),
    "leg_front_left": ("lShoulder", "lArm", "lForearm", "lWrist", "lHand", "lFinger"),
    "leg_back_right": ("rLeg", "rLowerLeg", "rAnkle", "rFoot", "rToe"),
    "leg_front_right": ("rShoulder", "rArm", "rForearm", "rWrist", "rHand", "rFinger"),
    "spine": ("spine01", "spine02"),
    "head": ("neck01", "neck02", "neck03", "neck04", "head", "nose"),
}
LEAF_DIM, LEGS_DIM, ROOT_DIM = 2, 3, 3


def part_columns() -> dict[str, np.ndarray]:
    """Columns of `prior_features` rows that belong to each leaf."""
    cols = {}
    n_rot = 4 * len(PRIOR_JOINTS)
    for part, names in PARTS.items():
        c = []
        for name in names:
            j = JOINT_NAMES.index(name)
            if j in PRIOR_JOINTS:
                k = PRIOR_JOINTS.index(j)
                c += list(range(4 * k, 4 * k + 4))
            if j in PRIOR_TRANSLATIONS:
                k = PRIOR_TRANSLATIONS.index(j)
                c += list(range(n_rot + 3 * k, n_rot + 3 * k + 3))
        cols[part] = np.array(c)
    return cols


@dataclass
class PosePrior:
    model: HGPLVM
    leaves: dict[str, Node]
    mean: np.ndarray        # (D,) feature normalisation
    std: np.ndarray
    rows: np.ndarray        # (N, D) training rows (features, unnormalised)


def build_prior(quats: np.ndarray, translations: np.ndarray, max_poses: int = 400, iters: int = 300,
                seed: int = 0, progress=None, dims: tuple[int, int, int] = (LEAF_DIM, LEGS_DIM, ROOT_DIM)) -> PosePrior:
    """(F, 43, 4) rotations, (F, 43, 3) translations -> a fitted 9-node H-GPLVM; dims = latent sizes of
    (each leaf, the legs node, the root)."""
    rows = prior_features(quats, translations)
    rng = np.random.default_rng(seed)
    if len(rows) > max_poses:
        rows = rows[np.sort(rng.choice(len(rows), max_poses, replace=False))]
    mean, std = rows.mean(0), rows.std(0) + 1e-3
    root, leaves = _tree(rows, mean, std, dims)
    torch.manual_seed(seed)
    model = HGPLVM(root)
    model.fit(iters=iters, progress=progress)
    return PosePrior(model, leaves, mean, std, rows)


def _tree(rows, mean, std, dims=(LEAF_DIM, LEGS_DIM, ROOT_DIM)):
    """The 9-node hierarchy over normalised rows -> (root node, {leaf name: node})."""
    y = torch.from_numpy((rows - mean) / std).float()
    leaves = {p: Node(p, int(dims[0]), data=y[:, c]) for p, c in part_columns().items()}
    legs = Node("legs", int(dims[1]), children=[leaves[p] for p in PARTS if p.startswith("leg_")])
    root = Node("root", int(dims[2]), children=[leaves["tail"], legs, leaves["spine"], leaves["head"]])
    return root, leaves


_PARAMS = ("A", "log_len", "log_var", "log_noise")


def save_prior(prior: PosePrior, path) -> None:
    """npz (no pickle): training rows, normalisation, and every node's back-constraint and kernel."""
    from ..files import atomic_savez
    n = prior.model.root
    dims = np.array([prior.leaves["tail"].latent_dim, n.children[1].latent_dim, n.latent_dim])
    arrays = {"rows": prior.rows, "mean": prior.mean, "std": prior.std, "dims": dims}
    for node in prior.model._walk(prior.model.root):
        for k in _PARAMS:
            arrays[f"{node.name}.{k}"] = getattr(node, k).detach().numpy()
        arrays[f"{node.name}.bc_len"] = np.array(node.bc_len)
    atomic_savez(path, **arrays)


def load_prior(path) -> PosePrior:
    """A prior saved by `save_prior`; a missing, empty, truncated or foreign file, wrong shapes or dtypes,
    NaN/inf or a file that needs pickle -> a one-line InputError naming the file and the fix."""
    from ..errors import InputError
    from ..npz import array, read_npz
    fix = ("give --prior (or RGBDDOG_PRIOR) a file written by 'rgbddog prior train', or leave both out for the "
           "shipped prior")
    d = read_npz(path, "pose prior", fix)
    where = f"pose prior '{path}'"
    try:
        rows = array(d, "rows", where, (None, None))
        n, dim = rows.shape
        if n < 2 or dim != sum(len(c) for c in part_columns().values()):
            raise InputError(f"{where}: 'rows' has shape {rows.shape}, expected (N >= 2, "
                             f"{sum(len(c) for c in part_columns().values())})")
        mean, std = array(d, "mean", where, (dim,)), array(d, "std", where, (dim,))
        if not (std > 0).all():
            raise InputError(f"{where}: 'std' has entries <= 0")
        dims = (tuple(int(v) for v in array(d, "dims", where, (3,), kind="int")) if "dims" in d
                else (LEAF_DIM, LEGS_DIM, ROOT_DIM))
        if not all(1 <= q <= 16 for q in dims):
            raise InputError(f"{where}: latent sizes 'dims' {dims} must be 1..16")
        root, leaves = _tree(rows, mean, std, dims)
        model = HGPLVM(root)
        for node in model._walk(root):
            for k, shape in zip(_PARAMS, ((n, node.latent_dim), (), (), ())):
                setattr(node, k, torch.from_numpy(array(d, f"{node.name}.{k}", where, shape).astype(np.float32)))
            node.bc_len = float(array(d, f"{node.name}.bc_len", where, ()))
            if not node.bc_len > 0:
                raise InputError(f"{where}: '{node.name}.bc_len' must be > 0")
    except InputError as e:
        raise InputError(f"{e}; {fix}") from None
    return PosePrior(model, leaves, mean, std, rows)


def reconstruct_training(prior: PosePrior, from_leaves: bool = False) -> np.ndarray:
    """The prior's own reading of its training poses: root latents -> legs and leaf latents -> features,
    all by GP posterior means down the tree (from_leaves: each leaf from its own fitted latents, the
    floor of a fit that optimises the leaves, as `refine.fit` does). -> (N, D) feature rows (unnormalised)."""
    m = prior.model
    fitted = m.fitted()
    out = np.zeros_like(prior.rows)
    cols = part_columns()

    def down(node, x):
        if not node.children:
            out[:, cols[node.name]] = m.reconstruct(node, fitted[node.name][1] if from_leaves else x, fitted).numpy()
            return
        y = m.reconstruct(node, x, fitted)
        k = 0
        for c in node.children:
            down(c, y[:, k:k + c.latent_dim])
            k += c.latent_dim
    down(m.root, fitted["root"][1])
    return out * prior.std + prior.mean


def read_back_error_mm(prior: PosePrior, offsets: np.ndarray, from_leaves: bool = False) -> float:
    """Mean joint distance (mm) between the training poses and their reading through the tree
    (`reconstruct_training`), both posed on the skeleton `offsets` (43, 3) with the root fixed."""
    from ..body.kinematics import forward_kinematics
    n = len(prior.rows)
    identity, zeros = np.tile([1.0, 0, 0, 0], (n, 43, 1)), np.zeros((n, 43, 3))
    joints = []
    for r in (prior.rows, reconstruct_training(prior, from_leaves)):
        q, t = features_to_pose(r, identity, zeros)
        joints.append(forward_kinematics(offsets, q, np.zeros((n, 3)), t)[0])
    return 1000 * float(np.linalg.norm(joints[1] - joints[0], axis=-1).mean())


def pose_rows_from_motions(motions, mirror: bool = True, threshold: float = 0.1):
    """Motions -> their poses (and mirror images), with the paper's near-duplicate rule applied per
    motion -> ((P, 43, 4) quaternions, (P, 43, 3) translations)."""
    from ..motion.poseset import mirror_motion, remove_near_duplicates
    qs, ts = [], []
    for m in motions:
        for mm in ((m, mirror_motion(m)) if mirror else (m,)):
            keep = remove_near_duplicates(mm.quats, threshold)
            qs.append(mm.quats[keep])
            ts.append(mm.translations[keep])
    return np.concatenate(qs), np.concatenate(ts)


class PriorDecoder:
    """Differentiable GP posterior means of a fitted prior, for optimising poses through it.

    Every node's mean is k(x*, X) @ alpha with alpha = K(X)^-1 Y precomputed, so decoding is a few
    small matmuls. Latent shapes: root (B, 3), legs (B, 3), each leaf (B, 2).
    """

    def __init__(self, prior: PosePrior):
        m = prior.model
        fitted = m.fitted()
        self.nodes = {n.name: n for n in m._walk(m.root)}
        self.latents = {k: x for k, (_, x) in fitted.items()}                 # (N, q) training latents
        with torch.no_grad():
            self.alpha = {k: torch.linalg.solve(self.nodes[k].kernel(x), y) for k, (y, x) in fitted.items()}
            self.kern = {k: (n.log_len.detach().clone(), n.log_var.detach().clone()) for k, n in self.nodes.items()}
        self.cols = {k: torch.from_numpy(c) for k, c in part_columns().items()}
        self.dim = prior.rows.shape[1]
        self.mean = torch.from_numpy(prior.mean).float()
        self.std = torch.from_numpy(prior.std).float()

    def node_mean(self, name: str, x: torch.Tensor) -> torch.Tensor:
        return rbf(x, self.latents[name], *self.kern[name]) @ self.alpha[name]

    def leaves_from_root(self, x_root: torch.Tensor) -> dict[str, torch.Tensor]:
        """(B, 3) root latents -> {leaf: (B, 2)} by the means down the tree."""
        out = {}

        def down(node, x):
            if not node.children:
                out[node.name] = x
                return
            y = self.node_mean(node.name, x)
            k = 0
            for c in node.children:
                down(c, y[:, k:k + c.latent_dim])
                k += c.latent_dim
        down(self.nodes["root"], x_root)
        return out

    def features(self, leaf_latents: dict[str, torch.Tensor]) -> torch.Tensor:
        """{leaf: (B, 2)} -> (B, D) feature rows (unnormalised: quaternions and shoulder translations)."""
        B = next(iter(leaf_latents.values())).shape[0]
        y = torch.zeros(B, self.dim)
        for name, x in leaf_latents.items():
            y[:, self.cols[name]] = self.node_mean(name, x)
        return y * self.std + self.mean
