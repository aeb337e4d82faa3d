"""rgbddog: dog pose and shape from depth images.

    import rgbddog
    pred = rgbddog.predict("recording/")          # or an (F, H, W) depth array and intrinsics
    pred.joints3d                                  # (F, 43, 3) metres, camera frame
    pred.save("out/")                              # what `rgbddog predict` writes

`predict` and `Prediction` live in `rgbddog.pipeline`; torch is imported on first use, not here.
"""
from .version import __version__  # noqa: E402,F401
__all__ = ["PredictConfig", "Prediction", "predict"]


def __getattr__(name):
    if name in __all__:
        from . import pipeline
        return getattr(pipeline, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
