"""What `predict` runs, as one frozen dataclass importable without torch: the CLI builds its options
from these fields and defaults, and `rgbddog.predict(..., **options)` takes the same names."""
from __future__ import annotations

import math
from dataclasses import dataclass, field

from ..errors import InputError
from ..net.config import DECODER_NAMES, DEFAULT_DECODER, DEFAULT_SCALES
from ..refine.config import DEFAULT_REFINE, REFINE_MODES, FitConfig


#: frames per second of the exports when neither --fps nor the recording gives one
DEFAULT_FPS = 30.0
#: segment.METHODS, written out so that the CLI's options load without scipy (a test checks they agree)
SEGMENT_METHODS = ("auto", "continuity", "background", "floor")
#: the frames skeleton.bvh and animation.glb can be written in (PredictConfig.frame)
FRAMES = ("floor", "camera")


def _opt(default, help: str, **more):
    return field(default=default, metadata={"help": help, **more})


@dataclass(frozen=True)
class PredictConfig:
    """One prediction run. Each field is a `rgbddog predict` option (`side_check` -> `--side-check`) with
    its help in the metadata, and a keyword of `rgbddog.predict`."""
    decoder: str = _opt(DEFAULT_DECODER, "soft: sub-pixel soft-argmax (measured better); paper: argmax + "
                        "quarter-pixel offset.", choices=DECODER_NAMES)
    flip: bool = _opt(True, "Average with the mirrored crop (test-time augmentation, 2x the network time).")
    scales: tuple = _opt(DEFAULT_SCALES, "Crop zooms to average over (test-time augmentation, one network pass "
                         "each); '1' for none.")
    side_check: bool = _opt(True, "Exchange left/right leg chains the network put on the wrong side of the body.")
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
    device: str = _opt("cpu", "Where the network runs: cpu, cuda, cuda:1, ...")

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
