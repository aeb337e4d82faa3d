"""What `predict` runs, as one frozen dataclass importable without torch: the CLI builds its options
from these fields and defaults, and `rgbddog.predict(..., **options)` takes the same names.

Profiles (`PROFILES`, `PredictConfig.for_profile`): named sets of field values, measured for speed and
accuracy in docs/benchmarks.md "Profiles"; best is the fields' defaults. Options given explicitly win over
the profile's."""
from __future__ import annotations

import math
from dataclasses import dataclass, field

from ..errors import InputError
from ..net.config import DECODER_NAMES, DEFAULT_DECODER, DEFAULT_SCALES, check_device
from ..refine.config import DEFAULT_REFINE, REFINE_MODES, FitConfig


#: frames per second of the exports when neither --fps nor the recording gives one
DEFAULT_FPS = 30.0
#: segment.METHODS, written out so that the CLI's options load without scipy (a test checks they agree)
SEGMENT_METHODS = ("auto", "continuity", "background", "floor")
#: the frames skeleton.bvh and animation.glb can be written in (PredictConfig.frame)
FRAMES = ("floor", "camera")


#: the fields each profile sets; the rest keep their defaults. best = the defaults: six network passes and
#: the full fit (H-GPLVM + mesh), the one that also gives the fitted dog (skeleton.bvh, animation.glb,
#: meshes); balanced and fast: two passes (flip) or one, and refine.fast (joints only). Measured in
#: docs/benchmarks.md "Profiles" (issue 18): on the synthetic test split fast's joints are as accurate.
PROFILES = {
    "best": {},
    "balanced": {"scales": (1.0,), "refine": "fast"},
    "fast": {"flip": False, "scales": (1.0,), "refine": "fast", "grow_box": False},
}


def _opt(default, help: str, **more):
    return field(default=default, metadata={"help": help, **more})


@dataclass(frozen=True)
class PredictConfig:
    """One prediction run. Each field is a `rgbddog predict` option (`side_check` -> `--side-check`) with
    its help in the metadata, and a keyword of `rgbddog.predict`. Build one from a profile with
    `for_profile`; `profile` then names it (informational: the values are the fields)."""
    profile: str = _opt("best", "A set of the options below, measured (docs/benchmarks.md 'Profiles'): best (the "
                        "defaults: 6 network passes, the full fit with the animated dog), balanced (2 passes, the "
                        "fast refinement), fast (1 pass, the fast refinement: real time on a laptop CPU); options "
                        "given explicitly win.", choices=tuple(PROFILES))
    decoder: str = _opt(DEFAULT_DECODER, "soft: sub-pixel soft-argmax (measured better); paper: argmax + "
                        "quarter-pixel offset.", choices=DECODER_NAMES)
    flip: bool = _opt(True, "Average with the mirrored crop (test-time augmentation, 2x the network time).")
    scales: tuple = _opt(DEFAULT_SCALES, "Crop zooms to average over (test-time augmentation, one network pass "
                         "each); '1' for none.")
    side_check: bool = _opt(True, "Exchange left/right leg chains the network put on the wrong side of the body.")
    grow_box: bool = _opt(True, "For masks found from the depth: one more network pass, and the crop's box grown "
                          "to its joints (a segmenter misses the unread tail, so its box ends short).")
    refine: str = _opt(DEFAULT_REFINE, "prior: fit the H-GPLVM pose prior to the network's joints; prior+mesh: "
                       "also align the dog's mesh to the depth points (docs/prior.md: the measured choice).",
                       choices=REFINE_MODES)
    shape: str = _opt("estimate", "The dog's shape for the refinement: 'estimate' (from the predicted bone "
                      "lengths), a preset or a params JSON.")
    warm_start: bool = _opt(FitConfig.warm_start, "Fit frames in order, each from the previous one (else all "
                            "frames together, batched).")
    temporal: float = _opt(FitConfig.temporal, "Weight of the temporal smoothness term between consecutive "
                           "frames (0 for unrelated frames).")
    fps: float | None = _opt(None, "Frame rate written to skeleton.bvh, animation.glb and the video; default: "
                             "the recording's (fps in its intrinsics.json), else 30.", type=float)
    frame: str = _opt("floor", "Frame of skeleton.bvh and animation.glb: floor (gravity-aligned, y up, the floor "
                      "fitted from the depth at y = 0; the camera frame when none is found) or camera (the camera "
                      "frame turned 180 degrees about x). joints3d.csv and meshes/ stay in the camera frame.",
                      choices=FRAMES)
    segment: str = _opt("auto", "How the dog is found in frames without a mask (docs/segmentation.md): auto "
                        "(background model where the recording allows, with depth continuity), continuity, "
                        "background, floor (the older floor-plane + largest-blob rule).", choices=SEGMENT_METHODS)
    batch: int = _opt(16, "Frames per network batch.")
    device: str = _opt("auto", "Where the network runs: auto (a CUDA GPU when torch sees one, else the CPU), cpu, "
                       "cuda, cuda:1, mps.")

    @classmethod
    def for_profile(cls, profile: str = "best", **options) -> "PredictConfig":
        """The profile's values (`PROFILES`), then `options` over them; validated."""
        if profile not in PROFILES:
            raise InputError(f"unknown profile '{profile}'; choose from {', '.join(PROFILES)}")
        return cls(**(PROFILES[profile] | options), profile=profile).validate()

    def validate(self) -> "PredictConfig":
        """One-line InputErrors naming the option and the fix; returns self."""
        if self.decoder not in DECODER_NAMES:
            raise InputError(f"unknown decoder '{self.decoder}'; choose from {', '.join(DECODER_NAMES)}")
        if self.refine not in REFINE_MODES:
            raise InputError(f"unknown refinement '{self.refine}'; choose from {', '.join(REFINE_MODES)}")
        if not self.scales or not all(isinstance(v, (int, float)) and 0.5 <= v <= 2.0 for v in self.scales):
            raise InputError(f"scales {self.scales} must be zooms between 0.5 and 2 (e.g. 0.9,1.0,1.1, or 1 for none)")
        fps_ok = self.fps is None or (isinstance(self.fps, (int, float)) and math.isfinite(self.fps) and self.fps > 0)
        if not fps_ok or not self.temporal >= 0:
            raise InputError("--fps must be > 0 and --temporal >= 0")
        if self.frame not in FRAMES:
            raise InputError(f"unknown frame '{self.frame}'; choose from {', '.join(FRAMES)}")
        if self.segment not in SEGMENT_METHODS:
            raise InputError(f"unknown segmentation '{self.segment}'; choose from {', '.join(SEGMENT_METHODS)}")
        if self.batch < 1:
            raise InputError("batch must be 1 or more")
        check_device(self.device)
        return self

    def fit_config(self) -> FitConfig:
        """The refinement's FitConfig with this run's warm start and temporal weight."""
        from dataclasses import replace
        return replace(FitConfig(), warm_start=self.warm_start, temporal=self.temporal).validate()


def resolve_fps(fps: float | None, recording_fps: float | None) -> float:
    """The frame rate a prediction's files use (frames per second): an explicit fps, else the recording's,
    else DEFAULT_FPS."""
    if fps is not None:
        return float(fps)
    return float(recording_fps) if recording_fps is not None else DEFAULT_FPS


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
