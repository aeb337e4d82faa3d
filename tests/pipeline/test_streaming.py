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


def test_results_on_disk_do_not_depend_on_the_block_size(recording, monkeypatch, tmp_path):
    """The per-frame results live in a FrameStore and every whole-sequence step walks them in blocks
    (framestore.BLOCK rows): blocks of 3 give the same arrays and byte-identical files."""
    from rgbddog import framestore
    opts = dict(refine="prior+mesh", flip=False, scales=(1.0,))
    whole = rgbddog.predict(recording, **opts)
    whole.save(tmp_path / "whole", overlays=False, meshes=False)
    monkeypatch.setattr(framestore, "BLOCK", 3)
    small = rgbddog.predict(recording, **opts)
    small.save(tmp_path / "small", overlays=False, meshes=False)
    assert isinstance(small.joints3d, np.memmap) and small.store.dir.exists()
    for name in ("joints3d", "joints2d", "network_joints3d", "scores"):
        assert np.array_equal(getattr(whole, name), getattr(small, name)), name
    for name in ("joints3d.csv", "joints2d.csv", "joints3d_network.csv", "skeleton.bvh", "animation.glb"):
        assert (tmp_path / "whole" / name).read_bytes() == (tmp_path / "small" / name).read_bytes(), name
    assert all(np.array_equal(a.unpack(), b.unpack()) for a, b in zip(whole.masks, small.masks))
