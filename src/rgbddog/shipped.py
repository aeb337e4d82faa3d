"""The shipped models and assets, resolved in one place as package data (`rgbddog/assets/`), so a
source checkout, an editable install and a wheel all find them.

Environment variables override the three models: RGBDDOG_MODEL (network weights), RGBDDOG_PRIOR
(pose prior npz), RGBDDOG_SHAPE_MODEL (PCA shape model npz). Each is read when asked, not at import.
"""
from __future__ import annotations

import os
from importlib.resources import files
from pathlib import Path

NETWORK = "rgbddog_cpu_medium.safetensors"
PRIOR = "rgbddog_prior.npz"
SHAPE_MODEL = "rgbddog_shape_model.npz"
TEMPLATE_MESH = "template_mesh.npz"


def asset_path(name: str) -> Path:
    """A file shipped in rgbddog/assets/."""
    return Path(str(files("rgbddog") / "assets" / name))


def network_path() -> Path:
    """The default pose network (its card: assets/rgbddog_cpu_medium.md)."""
    return Path(os.environ.get("RGBDDOG_MODEL") or asset_path(NETWORK))


def prior_path() -> Path:
    """The default H-GPLVM pose prior (its card: assets/rgbddog_prior.md)."""
    return Path(os.environ.get("RGBDDOG_PRIOR") or asset_path(PRIOR))


def shape_model_path() -> Path:
    """The default PCA shape model of dogs."""
    return Path(os.environ.get("RGBDDOG_SHAPE_MODEL") or asset_path(SHAPE_MODEL))
