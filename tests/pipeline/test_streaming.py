"""predict streams a recording: chunks of frames in, a few KB per frame kept, the refinement in windows;
the results do not depend on the chunk size, and a recording without masks is segmented (issue 16)."""
import shutil

import numpy as np

import rgbddog
from rgbddog.pipeline import run
from rgbddog.pipeline.config import SEGMENT_METHODS
from rgbddog.refine import sequence
from rgbddog.segment import METHODS


def test_segment_methods_agree():
    assert SEGMENT_METHODS == METHODS


def test_chunk_size_does_not_change_the_result(recording, monkeypatch):
    fast = dict(refine="none", flip=False, scales=(1.0,))
    whole = rgbddog.predict(recording, **fast)
    monkeypatch.setattr(run, "CHUNK", 3)                 # 8 frames in chunks of 3, 3, 2
    chunked = rgbddog.predict(recording, **fast)
    assert (whole.frames == chunked.frames).all() and np.array_equal(whole.joints3d, chunked.joints3d)
    assert whole.world == chunked.world and np.allclose(whole.cam_to_world, chunked.cam_to_world)


def test_refinement_in_windows(recording, monkeypatch):
    """Windows of 5 frames sharing 2: every frame fitted once, the mesh term's clouds read in order,
    close to the fit of the sequence in one window."""
    opts = dict(refine="prior+mesh", flip=False, scales=(1.0,))
    one = rgbddog.predict(recording, **opts)
    monkeypatch.setattr(sequence, "WINDOW", 5)
    monkeypatch.setattr(sequence, "OVERLAP", 2)
    windows = rgbddog.predict(recording, **opts)
    assert np.isfinite(windows.fit.loss).all() and not windows.fit.flagged.any()
    assert np.abs(windows.joints3d - one.joints3d).max() < 0.05
    assert np.nanmean(np.abs(windows.fit.loss - one.fit.loss)) < 0.01


def test_a_recording_without_masks_is_segmented_and_its_masks_written(recording, tmp_path):
    rec = tmp_path / "rec"
    shutil.copytree(recording, rec)
    shutil.rmtree(rec / "mask")
    pred = rgbddog.predict(rec, refine="none", flip=False, scales=(1.0,))
    assert len(pred.frames) == 8 and len(pred.masks) == 8
    pred.save(tmp_path / "out", overlays=False)
    written = sorted(p.name for p in (tmp_path / "out" / "mask").glob("*.png"))
    assert written == sorted(p.name for p in (recording / "mask").glob("*.png"))
    from rgbddog.io.recording import read_mask_png
    for name in written[:2]:                             # close to the renderer's true masks
        ours = read_mask_png(tmp_path / "out" / "mask" / name, (424, 512))
        true = read_mask_png(recording / "mask" / name, (424, 512))
        assert (ours & true).sum() / (ours | true).sum() > 0.8
