"""The refinement's choices, importable without torch (the CLI takes its defaults from here).

`REFINE_MODES`: none (the network alone), fast (`refine.fast`: the network's joints made consistent with
the sequence's bone lengths, a few ms per frame; no fitted dog), prior (fit the H-GPLVM pose prior, paper
Eq. 1), prior+mesh (also align the dog's mesh to the depth points); `FIT_MODES` are the ones that fit the
dog model (`refine.sequence.refine`). `DEFAULT_REFINE` is the measured best (docs/prior.md).
`FitConfig`: the fit's weights, iterations and options (`refine.fit`).
"""
from __future__ import annotations

from dataclasses import dataclass

from ..errors import InputError

REFINE_MODES = ("none", "fast", "prior", "prior+mesh")
FIT_MODES = ("prior", "prior+mesh")
DEFAULT_REFINE = "prior+mesh"


@dataclass(frozen=True)
class FitConfig:
    lambda_2d: float = 1.0
    candidates: int = 50
    iters_root: int = 40
    iters_leaves: int = 80
    iters_warm: int = 15
    lr: float = 0.03
    warm_start: bool = False
    temporal: float = 0.5         # measured better than 0 on the validation shards (docs/prior.md)
    mesh_weight: float = 1.0      # mesh-to-cloud term (mean matched distance, m) next to Eq. 1
    mesh_rounds: int = 3          # re-match up to this many times while the objective falls >= 5%
    mesh_iters: int = 40
    mesh_mutual: bool = False     # only mutual matches (Methods 4-5)
    mesh_pairs: int = 400         # matches sampled per frame per round
    leg_swap_check: bool = True   # also try the prediction with left/right front or hind legs exchanged
    bone_weights: bool = True     # W2 (bone-length deviation) on top of W1
    warm_restart: float = 1.5     # warm start: refit a frame cold when its loss exceeds this x the previous

    def validate(self) -> "FitConfig":
        """One-line InputErrors for values the fit cannot use; returns self."""
        if not (self.temporal >= 0 and self.lambda_2d >= 0 and self.mesh_weight >= 0):
            raise InputError("the refinement's temporal, lambda_2d and mesh_weight must be >= 0 (e.g. --temporal 0.5)")
        if min(self.candidates, self.iters_root, self.iters_leaves, self.iters_warm, self.mesh_iters,
               self.mesh_pairs) < 1 or self.mesh_rounds < 0 or not self.lr > 0 or not self.warm_restart > 0:
            raise InputError("the refinement's iteration counts, candidates and mesh pairs must be >= 1, "
                             "mesh_rounds >= 0, lr and warm_restart > 0")
        return self
