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


# ---------------------------------------------------------------- speed: region search, planes kept, pieces

def test_pieces_are_the_components_of_the_step_graph():
    """`pieces` (one scan with union-find) = connected components of the graph whose 4-neighbour edges
    join pixels across a depth step under step_tol (the sparse-graph definition), numbered in raster order."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components
    from rgbddog.segment.segmenter import pieces, step_tol
    rng = np.random.default_rng(3)
    H, W, fx = 40, 50, 365.0
    depth = 2.0 + 0.002 * rng.standard_normal((H, W))
    depth[10:25, 5:30] = 1.2                              # a step nearer: its own piece
    depth[:, 35:] += np.linspace(0, 0.6, H)[:, None]      # a slope (steps under the tolerance)
    keep = rng.random((H, W)) > 0.25
    lab, count = pieces(depth, keep, fx)
    ids = np.arange(H * W).reshape(H, W)
    r, c = [], []
    for a, b in (((slice(None), slice(0, -1)), (slice(None), slice(1, None))),
                 ((slice(0, -1), slice(None)), (slice(1, None), slice(None)))):
        ok = keep[a] & keep[b] & (np.abs(depth[a] - depth[b]) < step_tol(np.minimum(depth[a], depth[b]), fx))
        r.append(ids[a][ok])
        c.append(ids[b][ok])
    r, c = np.concatenate(r), np.concatenate(c)
    _, ref = connected_components(coo_matrix((np.ones(len(r)), (r, c)), shape=(H * W, H * W)), directed=False)
    ref = ref.reshape(H, W)
    assert (lab[~keep] == 0).all() and count == len(np.unique(ref[keep]))
    assert len(set(zip(lab[keep].tolist(), ref[keep].tolist()))) == count        # the same partition
    first = [np.flatnonzero(lab.reshape(-1) == k)[0] for k in range(1, count + 1)]
    assert (np.diff(first) > 0).all()                                            # raster order


@pytest.mark.parametrize("method", ["auto", "continuity"])
def test_region_search_gives_the_whole_frame_masks(person, method):
    fast, masks, _ = _run(person, method)
    slow = Segmenter(person["cam"], method, roi=False).prepare(person["depth"])
    for m, d in zip(masks, person["depth"]):
        assert _iou(m, slow.mask(d)[0]) > 0.98
    assert fast.stats["region"] >= 8 and slow.stats["region"] == 0
    assert fast.stats["plane_fits"] == 1                  # a fixed camera: the planes are kept


def test_a_lost_track_recovers(person):
    seg = Segmenter(person["cam"], "auto").prepare(person["depth"])
    for d in person["depth"][:4]:
        seg.mask(d)
    m, c, _, z, moved = seg.prev                           # a wrong track: a box in the far corner
    fake = np.zeros_like(m)
    fake[:20, -20:] = True
    seg.prev = (fake, c + np.array([3.0, -2.0, 0.0]), (0, 20, m.shape[1] - 20, m.shape[1]), z, moved)
    full = seg.stats["full"]
    got, reason = seg.mask(person["depth"][4])
    assert reason == "" and _iou(got, person["masks"][4]) > 0.85
    assert seg.stats["full"] == full + 1                   # nothing dog-like in the region: whole frame


def test_a_dog_entering_while_the_track_holds_a_box_is_found(in_out):
    """continuity takes the box while no dog is in view; the dog walking in elsewhere is found at once
    (a still track yields to motion outside its region)."""
    seg = Segmenter(in_out["cam"], "continuity")
    shown = np.flatnonzero(in_out["masks"].sum((1, 2)) >= 200)
    for k in range(shown[0]):
        m, _ = seg.mask(in_out["depth"][k])
    assert m.any() and not (m & in_out["masks"][shown[0] - 1]).any()     # the box
    m, reason = seg.mask(in_out["depth"][shown[0]])
    assert reason == "" and _iou(m, in_out["masks"][shown[0]]) > 0.8


def test_planes_are_fitted_again_when_the_camera_moves(person, in_out):
    seg = Segmenter(cam, "continuity")
    for d in person["depth"][:3]:
        seg.mask(d)
    assert seg.stats["plane_fits"] == 1
    shown = np.flatnonzero(in_out["masks"].sum((1, 2)) >= 200)
    m, reason = seg.mask(in_out["depth"][shown[1]])        # another scene: the old planes do not fit
    assert seg.stats["plane_fits"] == 2 and reason == "" and _iou(m, in_out["masks"][shown[1]]) > 0.8


def test_bits_near_the_dog_join_it_and_far_ones_do_not():
    """`_near_bits`: of the small pieces, those with a point within FRAGMENT (5 cm) of the dog's points
    (a tail broken into bits by the silhouette's noise) are taken whole; a bit farther away is not."""
    from rgbddog.segment.segmenter import FRAGMENT, _group, _near_bits
    lab = np.zeros((10, 30), np.int32)
    lab[2:8, 2:12] = 1                                    # the dog
    lab[4, 13:15] = 2                                     # a bit next to it
    lab[4, 25:27] = 3                                     # a bit 13 pixels away
    depth = np.full(lab.shape, 2.0)
    rays = np.stack(np.meshgrid(np.arange(30) * 0.004, np.arange(10) * 0.004), -1)   # ~8 mm a pixel at 2 m
    order, starts = _group(lab, 3)
    Df, Rf = depth.reshape(-1), rays.reshape(-1, 2)
    on = order[starts[1]:starts[2]]
    dog_pts = np.concatenate([Rf[on] * Df[on, None], Df[on, None]], 1)
    pix, pts = _near_bits(lab, np.array([2, 3]), order, starts, Df, Rf, dog_pts)
    assert sorted(lab.reshape(-1)[pix].tolist()) == [2, 2] and FRAGMENT < 13 * 0.008


def test_a_far_leg_behind_the_near_ones_joins_the_dog_a_lone_pixel_or_a_bit_beside_it_does_not():
    """`_near_bits` with a floor: a bit of 2+ pixels 5-12 cm from the dog joins it when it stands over the
    dog's footprint, extended on the far side (a far leg seen between the near ones); a single pixel there
    (a mixed pixel) and a bit beside the dog do not."""
    from rgbddog.segment.segmenter import FAR_FRAGMENT, FRAGMENT, _group, _near_bits
    floor = (np.array([0.0, -1.0, 0.0]), 0.5)              # camera 0.5 m above the floor, looking along it
    lab = np.zeros((10, 40), np.int32)
    lab[2:8, 2:12] = 1                                    # the dog
    lab[7, 5:7] = 2                                       # a far leg: 2 pixels, 8 cm behind
    lab[7, 9] = 3                                         # one pixel, 8 cm behind
    lab[7, 18:20] = 4                                     # 2 pixels beside the dog (10 cm from it), 8 cm behind
    depth = np.full(lab.shape, 2.0)
    depth[lab >= 2] = 2.08
    rays = np.stack(np.meshgrid(np.arange(40) * 0.004, 0.1 + np.arange(10) * 0.004), -1)   # heights 0.36-0.40 m
    order, starts = _group(lab, 4)
    Df, Rf = depth.reshape(-1), rays.reshape(-1, 2)
    on = order[starts[1]:starts[2]]
    dog_pts = np.concatenate([Rf[on] * Df[on, None], Df[on, None]], 1)
    pix, _ = _near_bits(lab, np.array([2, 3, 4]), order, starts, Df, Rf, dog_pts, floor)
    assert sorted(lab.reshape(-1)[pix].tolist()) == [2, 2] and FRAGMENT < 0.08 < FAR_FRAGMENT
    pix, _ = _near_bits(lab, np.array([2, 3, 4]), order, starts, Df, Rf, dog_pts)       # no floor: the same
    assert sorted(lab.reshape(-1)[pix].tolist()) == [2, 2]


def test_a_lone_reading_of_a_tail_tip_joins_the_dog_a_mixed_pixel_on_its_rim_or_floor_noise_does_not():
    """`_near_bits`: a lone reading 5-12 cm from the dog joins it only off the dog's rim (8-neighbours)
    and more than `plane_margin` (3 cm here) above the floor."""
    from rgbddog.segment.segmenter import FAR_FRAGMENT, FRAGMENT, _group, _near_bits, _rim
    floor = (np.array([0.0, -1.0, 0.0]), 0.306)            # the camera 0.306 m above the floor
    lab = np.zeros((20, 40), np.int32)
    lab[2:8, 12:22] = 1                                   # the dog, 5-9 cm up, at 2 m
    lab[4, 2] = 2                                         # a tail tip 10 pixels (8 cm) beyond it, 7 cm up
    lab[8, 15] = 3                                        # a pixel on its rim, 8 cm behind
    lab[11, 26] = 4                                       # a floor reading 1.5 cm up, 6 cm from the dog
    depth = np.full(lab.shape, 2.0)
    depth[lab == 3] = 2.08
    rays = np.stack(np.meshgrid(np.arange(40) * 0.004, 0.1 + np.arange(20) * 0.004), -1)
    depth[lab == 4] = 0.291 / rays[11, 26, 1]
    order, starts = _group(lab, 4)
    Df, Rf = depth.reshape(-1), rays.reshape(-1, 2)
    on = order[starts[1]:starts[2]]
    dog_pts = np.concatenate([Rf[on] * Df[on, None], Df[on, None]], 1)
    floor_pt = np.array([rays[11, 26, 0], rays[11, 26, 1], 1.0]) * depth[11, 26]
    assert FRAGMENT < np.linalg.norm(dog_pts - floor_pt, axis=1).min() < FAR_FRAGMENT
    pix, _ = _near_bits(lab, np.array([2, 3, 4]), order, starts, Df, Rf, dog_pts, floor, _rim(lab == 1))
    assert lab.reshape(-1)[pix].tolist() == [2]
    pix, _ = _near_bits(lab, np.array([2, 3, 4]), order, starts, Df, Rf, dog_pts, None, _rim(lab == 1))
    assert len(pix) == 0                                  # no floor: no lone readings


def test_auto_leaves_a_background_that_holds_the_dog(monkeypatch):
    """`Segmenter._dog_in_background`: when the dog found against the recording's background is only a
    part of the one depth continuity finds (a dog walking on a treadmill: its body is in the background),
    auto uses continuity; another object found by continuity does not count."""
    from rgbddog.camera import KINECT_V2
    from rgbddog.segment.segmenter import Segmenter
    H, W = KINECT_V2.height, KINECT_V2.width
    dog, legs, other = (np.zeros((H, W), bool) for _ in range(3))
    dog[200:260, 200:320] = True
    legs[240:260, 200:320] = True                          # the background took the body, kept the legs
    other[50:90, 400:450] = True
    answers = {}
    monkeypatch.setattr(Segmenter, "mask", lambda self, d: (answers[self.method], ""))
    seg = Segmenter(KINECT_V2, "auto")
    frames = np.zeros((12, H, W))
    answers.update(background=legs, continuity=dog)
    assert seg._dog_in_background(frames)
    answers.update(background=dog, continuity=dog)
    assert not seg._dog_in_background(frames)
    answers.update(background=legs, continuity=other)
    assert not seg._dog_in_background(frames)
