"""What `predict` runs, as one frozen dataclass importable without torch: the CLI builds its options
from these fields and defaults, and `rgbddog.predict(..., **options)` takes the same names."""
from __future__ import annotations

import math
from dataclasses import dataclass

from ..errors import InputError
from ..net.config import DECODER_NAMES, DEFAULT_DECODER, DEFAULT_SCALES
from ..refine.config import DEFAULT_REFINE, REFINE_MODES, FitConfig


@dataclass(frozen=True)
class PredictConfig:
    decoder: str = DEFAULT_DECODER          # net.config.DECODER_NAMES
    flip: bool = True                       # average with the mirrored crop (2x the network time)
    scales: tuple[float, ...] = DEFAULT_SCALES   # crop zooms averaged over (one network pass each)
    side_check: bool = True                 # exchange leg chains put on the wrong side of the body
    refine: str = DEFAULT_REFINE            # refine.config.REFINE_MODES
    shape: str = "estimate"                 # the dog for the refinement: estimate, a preset or a params JSON
    warm_start: bool = FitConfig.warm_start     # fit frames in order, each from the previous one
    temporal: float = FitConfig.temporal        # weight of the smoothness term between consecutive frames
    fps: float = 30.0                       # frame rate written to skeleton.bvh, animation.glb and videos
    batch: int = 16                         # frames per network batch
    device: str = "cpu"

    def validate(self) -> "PredictConfig":
        """One-line InputErrors naming the option and the fix; returns self."""
        if self.decoder not in DECODER_NAMES:
            raise InputError(f"unknown decoder '{self.decoder}'; choose from {', '.join(DECODER_NAMES)}")
        if self.refine not in REFINE_MODES:
            raise InputError(f"unknown refinement '{self.refine}'; choose from {', '.join(REFINE_MODES)}")
        if not self.scales or not all(isinstance(v, (int, float)) and 0.5 <= v <= 2.0 for v in self.scales):
            raise InputError(f"scales {self.scales} must be zooms between 0.5 and 2 (e.g. 0.9,1.0,1.1, or 1 for none)")
        if not (math.isfinite(self.fps) and self.fps > 0) or not self.temporal >= 0:
            raise InputError("--fps must be > 0 and --temporal >= 0")
        if self.batch < 1:
            raise InputError("batch must be 1 or more")
        return self

    def fit_config(self) -> FitConfig:
        """The refinement's FitConfig with this run's warm start and temporal weight."""
        from dataclasses import replace
        return replace(FitConfig(), warm_start=self.warm_start, temporal=self.temporal).validate()


def parse_scales(text: str) -> tuple[float, ...]:
    """'0.9,1.0,1.1' -> (0.9, 1.0, 1.1); a one-line InputError for anything but zooms in [0.5, 2]."""
    try:
        scales = tuple(float(v) for v in text.split(","))
    except ValueError:
        scales = ()
    if not scales or not all(0.5 <= v <= 2.0 for v in scales):
        raise InputError(f"--scales '{text}' is not a comma-separated list of zooms between 0.5 and 2 "
                         "(e.g. 0.9,1.0,1.1, or 1 for none)")
    return scales
