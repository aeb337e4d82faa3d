"""The pipeline as a Python API: depth frames in, 3D skeleton, pose and shape out (`predict`), the same
code `rgbddog predict` runs. Imports of torch happen when `predict` is called, not at import."""
from __future__ import annotations

from .config import PredictConfig

__all__ = ["PredictConfig", "Prediction", "predict"]


def __getattr__(name):          # predict and Prediction pull in torch: import them on first use
    if name in ("predict", "Prediction"):
        from . import run as _module
        return getattr(_module, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
