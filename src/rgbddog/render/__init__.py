"""Stage 3: synthetic depth: the scene rasteriser, sensor noise models, the per-frame renderer and recordings."""

NOISE_MODELS = ("none", "kinect_v2", "structured_light")   # sensor models (render.noise, render.structured_light)
