"""Segmentation: which pixels of a depth frame are the dog.

`dog_mask` is the one rule "a given mask wins, else segment": by default the older floor rule
(`floor.mask_from_depth`: floor plane removed, largest blob), or a `segmenter.Segmenter` (methods
auto, continuity, background, floor; frame after frame, with tracking), docs/segmentation.md.
`segment_frames` runs a Segmenter over a recording (`rgbddog segment`). `ground` fits a recording's
floor and the gravity-aligned frame the BVH and glTF are written in.
"""
from __future__ import annotations

import numpy as np

from ..camera import Intrinsics
from ..errors import InputError
from .floor import mask_from_depth
from .segmenter import METHODS, Segmenter, SpreadSample, background_depth, spread_sample  # noqa: F401


def dog_mask(depth_m: np.ndarray, cam: Intrinsics, mask: np.ndarray | None = None,
             segmenter: "Segmenter | str | None" = None) -> np.ndarray:
    """(H, W) depth in metres and an optional given (H, W) mask -> the (H, W) bool dog mask: the given
    mask when there is one, else `segmenter.mask(depth_m)` (a Segmenter, called frame after frame in
    order; or a method name, for one frame without tracking or background), else `mask_from_depth`.
    No dog found: InputError with the reason. The one place this rule lives."""
    if mask is not None:
        return np.asarray(mask, dtype=bool)
    if segmenter is None:
        return mask_from_depth(depth_m, cam.fx, cam.fy, cam.cx, cam.cy)
    seg = Segmenter(cam, segmenter) if isinstance(segmenter, str) else segmenter
    found, reason = seg.mask(depth_m)
    if reason:
        raise InputError(reason)
    return found


def segment_frames(source, cam: Intrinsics, method: str = "auto", background=None, progress=None):
    """Segment a recording -> (the Segmenter, a generator of (frame number, mask (H, W) bool, reason: ""
    or why no dog was found), in frame order). source: an iterable of `io.sensors.Frame`s, e.g.
    `io.recording.open_recording(...)`; with a background method and no `background` it is read twice:
    first SAMPLE_FRAMES frames spread over it for `Segmenter.prepare`, then every frame. background:
    (K, H, W) metres of the empty scene, or None. progress(done, total) after each frame."""
    from ..io.recording import depth_metres
    seg = Segmenter(cam, method, background)
    if seg.method in ("auto", "background") and background is None:
        length = getattr(source, "length", None)
        seg.prepare(spread_sample((depth_metres(f.depth_mm) for f in source), length=length))

    def run():
        done = 0
        for f in source:
            m, reason = seg.mask(depth_metres(f.depth_mm))
            done += 1
            if progress:
                progress(done, getattr(source, "length", None) or done)
            yield f.frame, m, reason
    return seg, run()
