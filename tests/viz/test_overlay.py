"""Overlay panels and contact sheets on small synthetic frames (no network, no rendering)."""
import numpy as np
import pytest

from rgbddog.viz.overlay import (HEADER_H, contact_sheet, crop_box, frame_label, overlay_image,
                                 overlay_panel, sheet_frames)

H, W = 96, 128


def scene(seed=0):
    """A floor, a far wall and an elliptical 'dog' at (70, 50); joints scattered over the dog."""
    rng = np.random.default_rng(seed)
    d = np.full((H, W), 3.0)
    d[70:] = 2.6
    yy, xx = np.mgrid[:H, :W]
    dog = ((xx - 70) / 12) ** 2 + ((yy - 50) / 7) ** 2 < 1
    d[dog] = 2.0
    uv = np.c_[rng.uniform(60, 80, 43), rng.uniform(44, 58, 43)]
    return d, uv


def test_panel_size_and_layout():
    d, uv = scene()
    img = overlay_panel(d, uv, scores=np.ones(43), frame=7)
    assert img.size == (W + H, H + HEADER_H) and img.mode == "RGB"
    a = np.asarray(img)
    # the left picture is the full frame: overlay_image's pixels outside the crop box
    full = np.asarray(overlay_image(d, uv, scores=np.ones(43)))
    l, t, r, b = crop_box(uv, (H, W))
    left = a[HEADER_H:, :W]
    outside = np.ones((H, W), bool)
    outside[t - 1:b + 1, l - 1:r + 1] = False
    assert np.array_equal(left[outside], full[outside])
    assert (left[t, l:r] == (250, 210, 40)).all()           # the crop box, yellow
    # odd sizes are padded to even ones (video codecs)
    img = overlay_panel(np.full((45, 60), 2.0), np.full((43, 2), 20.0))
    assert img.size == (60 + 46, 45 + HEADER_H + 1) and img.size[0] % 2 == 0 == img.size[1] % 2


def test_crop_contains_the_joints_and_scales_up():
    d, uv = scene()
    l, t, r, b = crop_box(uv, (H, W))
    assert r - l == b - t and 0 <= l and 0 <= t and r <= W and b <= H
    assert (uv[:, 0] >= l).all() and (uv[:, 0] < r).all() and (uv[:, 1] >= t).all() and (uv[:, 1] < b).all()
    assert b - t < H / 2                                      # a crop, not the frame
    crop = np.asarray(overlay_panel(d, uv, scores=np.ones(43)))[HEADER_H:, W:].astype(int)
    # the joints' colours appear in the crop, spread over most of it (scaled up to the frame's height)
    red = (np.abs(crop - (230, 60, 60)).sum(-1) < 30)
    ys, xs = np.nonzero(red)
    assert red.sum() > 50 and xs.max() - xs.min() > H / 2
    # the box is moved inside the frame at the border, never out of it
    assert crop_box(np.full((43, 2), [2.0, H - 2.0]), (H, W))[0] == 0
    assert crop_box(np.full((43, 2), [2.0, H - 2.0]), (H, W))[3] == H
    assert crop_box(np.full((43, 2), np.nan), (H, W)) == ((W - H) // 2, 0, (W - H) // 2 + H, H)


def test_frame_number_in_header():
    d, uv = scene()
    assert frame_label(12, np.full(43, 0.5)) == "frame 000012  conf 0.50"
    assert frame_label(None) == ""
    a = np.asarray(overlay_panel(d, uv, frame=12))[:HEADER_H, :W]
    b = np.asarray(overlay_panel(d, uv, frame=13))[:HEADER_H, :W]
    c = np.asarray(overlay_panel(d, uv))[:HEADER_H, :W]
    assert (a != b).any() and (a != c).any()
    assert (np.asarray(overlay_panel(d, uv, frame=12))[HEADER_H:] == np.asarray(overlay_panel(d, uv, frame=13))[HEADER_H:]).all()


def test_confidence_and_text_change_the_drawing():
    d, uv = scene()
    hi = np.asarray(overlay_panel(d, uv, scores=np.ones(43)))[HEADER_H:]
    lo = np.asarray(overlay_panel(d, uv, scores=np.full(43, 0.1)))[HEADER_H:]
    assert (hi != lo).any()
    # confident joints are drawn bigger: more coloured pixels in the crop
    coloured = lambda a: (a.max(-1).astype(int) - a.min(-1) > 60).sum()
    assert coloured(hi[:, W:]) > coloured(lo[:, W:])
    one = np.ones(43)
    one[5] = 0.0
    assert (np.asarray(overlay_panel(d, uv, scores=one)) != np.asarray(overlay_panel(d, uv, scores=np.ones(43)))).any()
    plain = np.asarray(overlay_panel(d, uv, scores=one))
    flagged = np.asarray(overlay_panel(d, uv, scores=one, text="flagged"))
    diff = np.argwhere((plain != flagged).any(-1))
    assert len(diff) and diff[:, 1].min() >= W                   # written on the crop only


def test_overlay_image_keeps_its_old_form():
    d, uv = scene()
    img = overlay_image(d, uv)
    assert img.size == (W, H)
    assert (np.asarray(overlay_image(d, uv, uv_gt=uv + 3)) != np.asarray(img)).any()
    uv_nan = uv.copy()
    uv_nan[3] = np.nan                                          # undrawable joints are left out
    assert overlay_image(d, uv_nan).size == (W, H)
    assert overlay_panel(np.zeros((H, W)), uv_nan, scores=np.full(43, np.nan), frame=0).size == (W + H, H + HEADER_H)


def test_contact_sheet_size():
    d, uv = scene()
    panels = [overlay_panel(d, uv, frame=k) for k in range(6)]
    pw, ph = panels[0].size
    sheet = contact_sheet(panels, columns=4, thumb_width=100, gap=4)
    th = round(ph * 100 / pw)
    assert sheet.size == (4 * 100 + 5 * 4, 2 * th + 3 * 4)
    assert contact_sheet(panels[:2], columns=4, thumb_width=100, gap=0).size == (200, th)
    assert contact_sheet([np.zeros((10, 20, 3), np.uint8)], thumb_width=40).size == (40 + 8, 20 + 8)
    with pytest.raises(ValueError):
        contact_sheet([])
    assert sheet_frames(40) == list(range(0, 40, 3)) and sheet_frames(8) == list(range(8))
    assert len(sheet_frames(1000)) <= 16


def test_contact_sheet_labels():
    tiles = [np.full((40, 80, 3), 90, np.uint8)] * 3
    plain = np.asarray(contact_sheet(tiles, columns=3, thumb_width=80, gap=2))
    labelled = np.asarray(contact_sheet(tiles, columns=3, thumb_width=80, gap=2, labels=["frame 0", "", "frame 9"]))
    assert plain.shape == labelled.shape
    changed = (plain != labelled).any(-1)
    assert changed[:, :82].any() and not changed[:, 84:164].any() and changed[:, 166:].any()


def test_save_overlays_writes_panels_and_the_sheet_beside_them(tmp_path):
    from types import SimpleNamespace

    from PIL import Image

    from rgbddog.camera import Intrinsics
    from rgbddog.pipeline.run import _save_overlays, open_inputs
    d, uv = scene()
    n = 5
    depth = np.stack([(d * 1000).astype(np.uint16)] * n)
    source = open_inputs(depth, Intrinsics(W, H, 300.0, 300.0, W / 2, H / 2))
    source.chunks = (lambda chunks: lambda k, masks=True: ((f * 10, dd, m) for f, dd, m in chunks(k, masks)))(source.chunks)  # frames 0, 10, ..
    pred = SimpleNamespace(frames=np.arange(0, 10 * n, 10), source=source,
                           joints2d=np.stack([uv] * n), scores=np.full((n, 43), 0.9), flagged=np.eye(n, dtype=bool)[1],
                           flag_reasons=("", "fit loss 3.2", "", "", ""), config=SimpleNamespace(fps=10.0))
    _save_overlays(pred, tmp_path, overlays=True, video="v.gif")
    pngs = sorted(p.name for p in (tmp_path / "overlays").glob("*.png"))
    assert pngs == [f"{f:06d}.png" for f in pred.frames]
    panel = Image.open(tmp_path / "overlays" / "000010.png")
    assert panel.size == (W + H, H + HEADER_H)
    flagged_crop = np.asarray(panel)[HEADER_H:, W:]
    plain_crop = np.asarray(Image.open(tmp_path / "overlays" / "000020.png"))[HEADER_H:, W:]
    assert (flagged_crop != plain_crop).any()                    # "flagged: fit loss 3.2" on frame 10 only
    sheet = Image.open(tmp_path / "contact_sheet.png")
    th = round((H + HEADER_H) * 320 / (W + H))
    assert sheet.size == (4 * 320 + 5 * 4, 2 * th + 3 * 4)
    assert Image.open(tmp_path / "v.gif").size == (W + H, H + HEADER_H)
    _save_overlays(pred, tmp_path / "video_only", overlays=False, video="v.gif")
    assert not (tmp_path / "video_only" / "contact_sheet.png").exists()
    assert not (tmp_path / "video_only" / "overlays").exists()


def test_a_long_gif_takes_every_kth_frame_at_the_real_speed(tmp_path, monkeypatch):
    """Pillow keeps every GIF frame until it writes: beyond GIF_MAX_FRAMES a GIF is a preview (every k-th
    frame, each shown k times as long), while overlays/ still has every frame."""
    from types import SimpleNamespace

    from PIL import Image

    from rgbddog.camera import Intrinsics
    from rgbddog.pipeline import run
    d, uv = scene()
    n = 7
    source = run.open_inputs(np.stack([(d * 1000).astype(np.uint16)] * n), Intrinsics(W, H, 300.0, 300.0, W / 2, H / 2))
    pred = SimpleNamespace(frames=np.arange(n), source=source, joints2d=np.stack([uv] * n),
                           scores=np.full((n, 43), 0.9), flagged=np.zeros(n, bool), flag_reasons=("",) * n,
                           config=SimpleNamespace(fps=10.0))
    monkeypatch.setattr(run, "GIF_MAX_FRAMES", 3)
    assert run.gif_step(7) == 3 and run.gif_step(3) == 1
    run._save_overlays(pred, tmp_path, overlays=True, video="v.gif")
    assert len(list((tmp_path / "overlays").glob("*.png"))) == 7
    with Image.open(tmp_path / "v.gif") as gif:
        assert gif.n_frames == 3 and gif.info["duration"] == 300          # frames 0, 3, 6; 100 ms x 3
    assert "one frame in 3" in run._video_name("v.gif", 7) and run._video_name("v.mp4", 7) == "v.mp4"
