"""Live input (issue 18): the one-frame mailbox drops the older frame when the pipeline is busy, the
stream stops its reader and releases the source, the per-frame pipeline matches the batch pipeline's
network joints, the refiner protocol, the CSVs written as frames come, and `rgbddog live`."""
import json
import threading
import time

import numpy as np
import pytest

from rgbddog.cli import main
from rgbddog.errors import InputError
from rgbddog.io.joints_csv import read_joints2d, read_joints3d
from rgbddog.io.live_sensors import paced, replay
from rgbddog.pipeline.live import Latest, LiveJoints, LivePipeline, LiveRecorder, LiveStream, latency_summary, live


@pytest.fixture(autouse=True, scope="module")
def torch_threads():
    """live sets torch's threads process-wide (TORCH_THREADS): give the other tests theirs back."""
    import torch
    own = torch.get_num_threads()
    yield
    torch.set_num_threads(own)


# ---------------------------------------------------------------- the mailbox and the stream, no network

def test_latest_keeps_the_newest_and_counts_the_dropped():
    box = Latest(drop=True)
    for k in range(3):
        box.put(k)
    assert box.get() == 2 and box.dropped == 2
    box.lost(3)
    assert box.dropped == 5
    box.put(7)
    box.close()
    assert box.get() == 7                                    # what was put before close is still read
    with pytest.raises(Exception):
        box.get()


def test_latest_without_drop_makes_the_producer_wait():
    box, got = Latest(drop=False), []

    def produce():
        for k in range(5):
            box.put(k)
        box.close()
    t = threading.Thread(target=produce)
    t.start()
    try:
        while True:
            got.append(box.get())
            time.sleep(0.005)
    except Exception:
        pass
    t.join(2)
    assert got == [0, 1, 2, 3, 4] and box.dropped == 0


class SlowPipeline:
    """LivePipeline's step, taking `work` seconds per frame."""

    def __init__(self, work):
        self.work, self.seen = work, []

    def step(self, frame, depth, mask, arrival, dropped):
        time.sleep(self.work)
        self.seen.append(frame)
        nan = np.full((43, 3), np.nan)
        return LiveJoints(frame, arrival, time.perf_counter() - arrival, nan, nan[:, :2], nan[:, 0], 0, "", "x",
                          dropped)


def test_a_busy_pipeline_drops_frames_and_keeps_latency_bounded():
    """100 frames/s into a pipeline taking 25 ms a frame: about 3 in 4 dropped, never queued, so the
    latency stays about one frame's work (plus a wait of up to one period), not growing."""
    items = ((k, np.zeros((4, 4), np.uint16), None) for k in range(60))
    pipe, released = SlowPipeline(0.025), []
    stream = LiveStream(pipe, paced(items, 100.0), True, time.perf_counter, lambda: released.append(1))
    out = list(stream)
    assert released == [1]
    assert len(out) + stream.dropped == 60 and stream.dropped >= 20
    assert out[0].frame == 0 and [o.frame for o in out] == sorted(o.frame for o in out)
    lat = np.array([o.latency_s for o in out])
    assert np.median(lat) < 0.1 and lat[-10:].max() < 0.2    # a queue would reach 60 x 25 ms = 1.5 s
    s = latency_summary(out, stream.dropped)
    assert s["frames"] == len(out) and s["dropped"] == stream.dropped and s["latency_p95_s"] >= s["latency_p50_s"]


def test_a_source_that_is_not_real_time_loses_nothing():
    items = ((k, np.zeros((4, 4), np.uint16), None, None) for k in range(20))
    stream = LiveStream(SlowPipeline(0.002), items, False, time.perf_counter, None)
    assert [o.frame for o in stream] == list(range(20)) and stream.dropped == 0


def test_stopping_early_stops_the_reader_and_releases_the_source():
    closed = []

    def endless():
        try:
            k = 0
            while True:
                yield k, np.zeros((4, 4), np.uint16), None, None
                k += 1
        finally:
            closed.append("source")
    stream = LiveStream(SlowPipeline(0.0), endless(), True, time.perf_counter, lambda: closed.append("release"))
    for j in stream:
        if j.frame >= 3:
            break
    stream.close()
    time.sleep(0.1)
    assert closed == ["source", "release"]
    assert not any(t.name == "rgbddog-live-reader" for t in threading.enumerate())


def test_a_source_error_reaches_the_consumer():
    def broken():
        yield 0, np.zeros((4, 4), np.uint16), None, None
        raise InputError("no frame from the sensor")
    stream = LiveStream(SlowPipeline(0.0), broken(), False, time.perf_counter, None)
    with pytest.raises(InputError, match="no frame from the sensor"):
        list(stream)


# ---------------------------------------------------------------- the network, per frame

@pytest.fixture(scope="module")
def pipeline(recording):
    src = replay(recording, realtime=False)
    return LivePipeline(src.cam)


def test_live_joints_match_the_batch_pipelines_network_joints(recording, pipeline):
    import rgbddog
    batch = rgbddog.predict(recording, refine="none", flip=False, scales=(1.0,), device="cpu")
    stream = live(replay(recording, realtime=False), model=pipeline.net)
    out = list(stream)
    assert [o.frame for o in out] == list(batch.frames) and stream.dropped == 0
    assert all(o.ok for o in out)
    assert np.allclose(np.stack([o.joints_cam for o in out]), batch.network_joints3d, atol=1e-4)
    assert np.allclose(np.stack([o.joints2d for o in out]), batch.network_joints2d, atol=1e-2)
    assert [o.mask_area for o in out] == list(batch.mask_area)
    assert all(o.latency_s > 0 and o.dropped == 0 for o in out)


class Shift:
    """A refiner: moves the joints 10 cm along x and remembers what it saw."""

    def __init__(self):
        self.calls = 0

    def step(self, joints_cam, scores):
        assert joints_cam.shape == (43, 3) and scores.shape == (43,)
        self.calls += 1
        return joints_cam + [0.1, 0.0, 0.0]


def test_the_refiner_protocol_and_skipped_frames(recording, pipeline):
    f = next(iter(replay(recording, realtime=False).frames))
    plain = pipeline.step(f[0], f[1], f[2])
    pipeline.refiner = Shift()
    try:
        refined = pipeline.step(f[0], f[1], f[2])
        assert pipeline.refiner.calls == 1
        assert np.allclose(refined.joints_cam, plain.joints_cam + [0.1, 0, 0])
        assert not np.allclose(refined.joints2d, plain.joints2d)              # projected again
        empty = pipeline.step(f[0] + 1, f[1], np.zeros_like(f[2]))             # a given empty mask: no dog
        assert not empty.ok and "no dog pixels" in empty.skipped and np.isnan(empty.joints_cam).all()
        assert pipeline.refiner.calls == 1                                    # not called without joints
    finally:
        pipeline.refiner = None
    with pytest.raises(InputError, match="camera is 512x424"):
        pipeline.step(0, np.zeros((10, 10), np.uint16))
    with pytest.raises(InputError, match="step"):
        LivePipeline(pipeline.cam, model=pipeline.net, refiner=object())
    with pytest.raises(InputError, match="threads"):
        LivePipeline(pipeline.cam, model=pipeline.net, threads=0)
    import torch
    assert torch.get_num_threads() == 1                                   # TORCH_THREADS, set by the fixture's


def test_live_segments_frames_without_masks(recording, pipeline):
    stream = live(replay(recording, realtime=False, masks=False), model=pipeline.net, segment="continuity")
    out = [j for _, j in zip(range(3), stream)]
    stream.close()
    assert len(out) == 3 and all(o.ok and o.mask_area > 500 for o in out)


def test_the_recorder_writes_csvs_the_readers_read(tmp_path):
    rng = np.random.default_rng(0)
    rows = [LiveJoints(k, 10.0 + k / 30, 0.04, rng.normal(size=(43, 3)) + [0, 0, 2], rng.uniform(0, 400, (43, 2)),
                       rng.uniform(0, 1, 43), 1200, "truncated" if k == 1 else "", "", 0) for k in range(3)]
    nan = np.full((43, 3), np.nan)
    rows.append(LiveJoints(3, 10.1, 0.01, nan, nan[:, :2], nan[:, 0], 0, "", "no dog-like object", 2))
    with LiveRecorder(tmp_path) as rec:
        for r in rows:
            rec.add(r)
        assert rec.rows == 4
    frames, j3, s3 = read_joints3d(tmp_path / "joints3d.csv")
    assert list(frames) == [0, 1, 2] and np.allclose(j3, np.stack([r.joints_cam for r in rows[:3]]), atol=1e-6)
    frames2, uv, _, area = read_joints2d(tmp_path / "joints2d.csv")
    assert list(frames2) == [0, 1, 2] and list(area) == [1200] * 3
    timing = (tmp_path / "timing.csv").read_text().splitlines()
    assert timing[0] == "frame,arrival_s,latency_ms,dropped,status" and timing[2].endswith(",flagged")
    assert timing[4] == "3,0.1000,10.0,2,skipped"
    assert "no dog-like object" in (tmp_path / "skipped.csv").read_text()
    assert "truncated" in (tmp_path / "flagged.csv").read_text()


# ---------------------------------------------------------------- the command

def test_rgbddog_live_replays_a_recording_into_a_folder(recording, tmp_path, capsys):
    out = tmp_path / "live"
    main(["live", "--sensor", "replay", str(recording), "--out", str(out), "--as-fast-as-possible"])
    said = capsys.readouterr()
    assert "8 frames, 0 dropped" in said.out and "latency" in said.out
    frames, joints, _ = read_joints3d(out / "joints3d.csv")
    assert len(frames) == 8 and np.isfinite(joints).all()
    info = json.loads((out / "rgbddog.json").read_text())
    assert info["written_by"] == "rgbddog live" and info["frames"] == 8 and info["dropped"] == 0
    assert "timing.csv" in info["files"]
    main(["live", "--sensor", "replay", str(recording), "--out", str(out), "--overwrite", "--frames", "2",
          "--as-fast-as-possible"])
    assert len(read_joints3d(out / "joints3d.csv")[0]) == 2


@pytest.mark.parametrize("args, message", [
    (["--sensor", "replay"], "needs a RECORDING"),
    (["--sensor", "azure", "REC"], "RECORDING is for --sensor replay"),
    (["--sensor", "replay", "REC", "--fps", "0"], "--fps and --seconds must be > 0"),
    (["--sensor", "azure", "--as-fast-as-possible"], "are for --sensor replay"),
])
def test_rgbddog_live_bad_usage_is_one_line(args, message, capsys):
    with pytest.raises(SystemExit) as e:
        main(["live"] + args)
    assert e.value.code == 2 and message in capsys.readouterr().err


def test_auto_builds_a_background_from_the_first_frames(recording, pipeline, monkeypatch):
    from rgbddog.pipeline import live as live_module
    monkeypatch.setattr(live_module, "BACKGROUND_FRAMES", 4)
    p = LivePipeline(pipeline.cam, model=pipeline.net, segment="auto")
    out = [p.step(fr, d, None) for fr, d, _, _ in replay(recording, realtime=False, masks=False).frames]
    assert p.background is None                                   # built (or found static) after 4 frames
    assert p.seg.method in ("auto", "continuity") and sum(o.ok for o in out) >= 7
    with pytest.raises(InputError, match="unknown segmentation"):
        LivePipeline(pipeline.cam, model=pipeline.net, segment="magic")
