"""Segmentation as a stage (segment.segmenter): methods on small cluttered scenes, tracking, reasons,
dog_mask's rule and `rgbddog segment`."""
import json

import numpy as np
import pytest
from PIL import Image

from rgbddog.camera import KINECT_V2 as cam
from rgbddog.errors import InputError
from rgbddog.render.clutter import render_clutter
from rgbddog.segment import dog_mask
from rgbddog.segment.segmenter import Segmenter, background_depth, spread_sample


def _iou(a, b):
    u = (a | b).sum()
    return 1.0 if u == 0 else (a & b).sum() / u


@pytest.fixture(scope="module")
def person():
    return render_clutter("person", frames=12, static_dog=True)


@pytest.fixture(scope="module")
def in_out():
    return render_clutter("in_out", frames=12, static_dog=True)


def _run(scene, method):
    seg = Segmenter(scene["cam"], method).prepare(scene["depth"])
    out = [seg.mask(d) for d in scene["depth"]]
    return seg, [m for m, _ in out], [r for _, r in out]


@pytest.mark.parametrize("method", ["auto", "continuity"])
def test_the_person_walking_past_never_takes_the_mask(person, method):
    seg, masks, reasons = _run(person, method)
    ious = [_iou(m, t) for m, t in zip(masks, person["masks"])]
    assert min(ious) > 0.85, np.round(ious, 2)
    assert not any(reasons)
    assert seg.resolved == ("background+continuity" if method == "auto" else "continuity")


def test_out_of_view_frames_get_an_empty_mask_and_a_reason(in_out):
    _, masks, reasons = _run(in_out, "auto")
    shown = in_out["masks"].sum((1, 2)) >= 200
    gone = ~in_out["masks"].any((1, 2))
    assert gone.any() and shown.any()
    for m, r, t, s, g in zip(masks, reasons, in_out["masks"], shown, gone):
        if g:                                           # the box on the floor is not taken for the dog
            assert not m.any() and "no dog-like object" in r
        if s:
            assert _iou(m, t) > 0.8 and r == ""


def test_dog_mask_rule():
    depth = np.full((cam.height, cam.width), 2.0)
    given = np.zeros(depth.shape, bool)
    given[10:20, 30:40] = True
    assert (dog_mask(depth, cam, given, segmenter="continuity") == given).all()
    with pytest.raises(InputError, match="no dog-like object"):   # a flat wall: nothing dog-like
        dog_mask(depth, cam, None, segmenter="continuity")
    with pytest.raises(InputError, match="no valid depth"):
        dog_mask(np.zeros_like(depth), cam, None, segmenter=Segmenter(cam, "auto"))


def test_bad_setup_is_one_line_input_error():
    with pytest.raises(InputError, match="not one of"):
        Segmenter(cam, "magic")
    seg = Segmenter(cam, "background")
    with pytest.raises(InputError, match="needs a background"):
        seg.mask(np.full((cam.height, cam.width), 2.0))
    seg = Segmenter(cam, "auto").prepare(np.full((3, cam.height, cam.width), 2.0))   # too few: continuity
    assert seg.resolved == "continuity"


def test_background_depth_skips_a_moving_near_object():
    rng = np.random.default_rng(0)
    frames = np.full((20, 30, 40), 3.0) + rng.normal(0, 0.003, (20, 30, 40))
    for k in range(20):
        frames[k, :, 2 * k:2 * k + 6] = 1.5               # something nearer, moving across
    frames[:, :5, :5] = 0.0                               # never a reading
    bg = background_depth(frames)
    assert np.abs(bg[5:, :] - 3.0).max() < 0.02 and (bg[:5, :5] == 0).all()


def test_spread_sample():
    assert spread_sample(range(10), 5, length=10) == [0, 2, 4, 7, 9]
    got = spread_sample(iter(range(1000)), 50)
    assert 25 <= len(got) <= 50 and got[0] == 0 and got[-1] > 900


def test_segment_cli_writes_masks_summary_and_skipped(tmp_path, in_out):
    from rgbddog.cli import main
    from rgbddog.io.recording import write_frame, write_intrinsics
    rec = tmp_path / "rec"
    for k, (d, m) in enumerate(zip(in_out["depth"], in_out["masks"])):
        write_frame(rec, 3 * k, d, m)
    write_intrinsics(rec, in_out["cam"])
    out = tmp_path / "seg"
    main(["segment", str(rec), "--out", str(out)])
    names = sorted(p.name for p in (out / "mask").iterdir())
    assert names == [f"{3 * k:06d}.png" for k in range(12)]
    summary = json.loads((out / "summary.json").read_text())
    assert summary["frames"] == 12 and summary["resolved"] == "background+continuity"
    gone = int((~in_out["masks"].any((1, 2))).sum())
    assert summary["skipped"] >= gone and summary["found"] == 12 - summary["skipped"]
    rows = (out / "skipped.csv").read_text().splitlines()
    assert rows[0] == "frame,reason" and len(rows) == 1 + summary["skipped"]
    m = np.array(Image.open(out / "mask" / names[len(names) // 2]))
    assert m.dtype == np.uint8 and set(np.unique(m)) <= {0, 255}
    with pytest.raises(SystemExit):                       # not empty, no --overwrite
        main(["segment", str(rec), "--out", str(out)])
    main(["segment", str(rec), "--out", str(out), "--overwrite", "--method", "floor"])
    assert json.loads((out / "summary.json").read_text())["method"] == "floor"
