"""Segmentation on cluttered synthetic scenes (render.clutter): mask IoU per method per scene, and
optionally the pose error with automatic against true masks.

    .venv/bin/python benchmarks/bench_segment.py [--frames 30] [--scenes open,person] [--pose] [--degrade]
                                                 [--split-box] [--no-roi] [--model FILE]

Scenes (render.clutter.SCENES): walking dogs of six breeds with walls, a room corner, a fence, a chair
and a box, a person walking past, a dog walking into and out of view; Kinect v2 noise. Each method
gets the scene's frames in order, after `prepare` on the same frames (the background model).

Columns: IoU against the true silhouette (the dog pixels visible in the depth, readings or not),
median and worst over the frames showing the dog (a frame without the dog counts 1 when the mask is
empty too); IoU on the pixels with a depth reading (what the pipeline uses); kept: frames whose mask
overlaps the dog by IoU > 0.5 out of the frames that show it (>= 200 pixels); wrong: frames with a
mask but no dog; ms per frame (wall clock) and CPU ms per frame (process time: what a shared machine
does not inflate), after one warm-up frame (numba's compiled kernels load once per process); for auto,
the whole-frame and region searches and the plane fits. --no-roi: every frame searched whole
(`Segmenter(..., roi=False)`), for comparison. --pose: PA-MPJPE (head units, all joints) of
rgbddog.predict (refine none, the shipped network) finding the masks itself (segment auto, the crop's
box grown to a first pass's joints: PredictConfig.grow_box; --no-grow-box: not) against the true masks
given, frames both kept. --degrade: the true masks degraded in controlled ways through the same network (eroded or
dilated by 1 pixel, only the pixels with a reading; auto's mask with the true 1-pixel border added, or
with its readings only, i.e. the crop box from the readings): what the network is sensitive to.
--split-box: with --pose, the crop's box from one mask and the network's pixels from the other (the box
from the true masks and the pixels from auto's, and the other way round): which of the two an automatic
mask's cost comes from (for a depth_only network the pixels only give the reference depth).
"""
import argparse
import time

import numpy as np

from rgbddog.render.clutter import SCENE_NAMES, render_clutter
from rgbddog.segment.segmenter import Segmenter, spread_sample

METHODS = ("auto", "continuity", "background", "floor")
MIN_DOG_PX = 200


def iou(a, b):
    u = (a | b).sum()
    return 1.0 if u == 0 else float((a & b).sum() / u)


def run_method(scene, method, roi=True):
    Segmenter(scene["cam"], method, roi=roi).prepare(spread_sample(scene["depth"])).mask(scene["depth"][0])
    seg = Segmenter(scene["cam"], method, roi=roi).prepare(spread_sample(scene["depth"]))
    t0, c0 = time.perf_counter(), time.process_time()
    masks = [seg.mask(d)[0] for d in scene["depth"]]
    ms = 1000 * (time.perf_counter() - t0) / len(masks)
    cpu = 1000 * (time.process_time() - c0) / len(masks)
    return np.array(masks), ms, cpu, seg


def degraded(scene, auto_masks):
    """name -> (F, H, W) masks: the true ones degraded in controlled ways, and auto's with the true border."""
    from scipy import ndimage
    true, read = scene["masks"], scene["depth"] > 0
    border = np.array([t & ~ndimage.binary_erosion(t) for t in true])
    return {"true eroded 1 px": np.array([ndimage.binary_erosion(t) for t in true]),
            "true dilated 1 px": np.array([ndimage.binary_dilation(t) for t in true]),
            "true, readings only": true & read,
            "auto + true 1-px border": auto_masks | border,
            "auto, readings only": auto_masks & read}


def score(masks, scene):
    true, depth = scene["masks"], scene["depth"]
    shows = true.sum((1, 2)) >= MIN_DOG_PX
    ious = np.array([iou(m, t) for m, t in zip(masks, true)])
    ious_read = np.array([iou(m & (d > 0), t & (d > 0)) for m, t, d in zip(masks, true, depth)])
    none = ~true.any((1, 2))
    wrong = int((none & masks.any((1, 2))).sum())
    sel = shows | none
    return dict(iou=float(np.median(ious[sel])), worst=float(ious[sel].min()),
                iou_read=float(np.median(ious_read[sel])),
                kept=int((ious[shows] > 0.5).sum()), shows=int(shows.sum()), wrong=wrong)


MODEL = None          # --model: the network's weights (None: the shipped one)
GROW_BOX = True       # --no-grow-box: predict's crop box from the found mask alone


def pa_mpjpe(scene, masks, use):
    """masks None: predict finds them itself (segment auto), as a user's run without masks does."""
    from rgbddog import predict
    from rgbddog.eval.metrics import joint_errors_3d
    pred = predict(scene["depth"].astype(np.float32), scene["cam"], masks=masks, refine="none", model=MODEL,
                   grow_box=GROW_BOX)
    frames = list(pred.frames)
    pos = [frames.index(k) for k in use if k in frames]
    kept = [k for k in use if k in frames]
    if not kept:
        return np.nan, kept
    err = joint_errors_3d(pred.joints3d[pos], scene["joints"][kept])["pa"]
    return float(err.mean()), kept


def pa_mpjpe_split(scene, box_masks, pix_masks, use):
    """PA-MPJPE with the crop box from box_masks and everything else from pix_masks: `net.infer.prepare_frame`
    is wrapped to place each frame's crop by the box mask of the frame whose pixel mask it is given."""
    import rgbddog.net.infer as infer
    from rgbddog.data.targets import crop_transform
    box_of = {pix_masks[k].tobytes(): box_masks[k] for k in use}
    original_prepare, original_transform = infer.prepare_frame, infer.crop_transform

    def prepare(depth_m, mask, model):
        mask = np.asarray(mask, bool)
        box = box_of.get(mask.tobytes())
        if box is None:                # predict changed the mask (e.g. cut at the image's edge): the nearest
            box = max((box_masks[k] for k in use), key=lambda b: (b & mask).sum() / max(1, (b | mask).sum()))
        infer.crop_transform = lambda _mask, S: crop_transform(box, S)
        try:
            return original_prepare(depth_m, mask, model)
        finally:
            infer.crop_transform = original_transform

    infer.prepare_frame = prepare
    try:
        return pa_mpjpe(scene, pix_masks, use)[0]
    finally:
        infer.prepare_frame = original_prepare


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--frames", type=int, default=30, help="frames per scene (evenly spread over the walk)")
    ap.add_argument("--scenes", default=",".join(SCENE_NAMES))
    ap.add_argument("--methods", default=",".join(METHODS))
    ap.add_argument("--pose", action="store_true", help="also PA-MPJPE with auto vs true masks (slower)")
    ap.add_argument("--degrade", action="store_true", help="with --pose: PA-MPJPE of degraded true masks")
    ap.add_argument("--split-box", action="store_true",
                    help="with --pose: the crop box from one mask, the pixels from the other")
    ap.add_argument("--model", default=None, help="with --pose: the network's weights (default: the shipped one)")
    ap.add_argument("--no-roi", action="store_true", help="search the whole frame every time")
    ap.add_argument("--no-grow-box", action="store_true",
                    help="with --pose: predict's crop box from the found mask alone (PredictConfig.grow_box off)")
    args = ap.parse_args()
    global MODEL, GROW_BOX
    MODEL, GROW_BOX = args.model, not args.no_grow_box
    t_all = time.time()
    rows, pose_rows = [], []
    for name in args.scenes.split(","):
        t0 = time.time()
        scene = render_clutter(name, frames=args.frames)
        print(f"# {name}: {scene['spec'].note}; {scene['spec'].breed}, {len(scene['depth'])} frames, "
              f"rendered in {time.time() - t0:.0f} s", flush=True)
        auto_masks = None
        for method in args.methods.split(","):
            masks, ms, cpu, seg = run_method(scene, method, roi=not args.no_roi)
            s = score(masks, scene)
            rows.append((name, method, seg.resolved, s, ms))
            searches = (f", {seg.stats['full']} whole-frame / {seg.stats['region']} region searches, "
                        f"{seg.stats['plane_fits']} plane fits") if method != "floor" else ""
            print(f"  {method:<11} ({seg.resolved}) IoU {s['iou']:.3f} (worst {s['worst']:.3f}), on readings "
                  f"{s['iou_read']:.3f}, kept {s['kept']}/{s['shows']}, wrong {s['wrong']}, {ms:.1f} ms/frame, "
                  f"CPU {cpu:.1f} ms/frame{searches}", flush=True)
            if method == "auto":
                auto_masks = masks
        if args.pose and auto_masks is not None:
            true = scene["masks"]
            use = [k for k in range(len(true)) if true[k].sum() >= MIN_DOG_PX and auto_masks[k].any()]
            e_true, kt = pa_mpjpe(scene, true, use)
            e_auto, ka = pa_mpjpe(scene, None, kt)         # predict's own auto masks (the same segmenter)
            e_true2, _ = pa_mpjpe(scene, true, ka) if ka != kt else (e_true, kt)
            pose_rows.append((name, e_true2, e_auto, len(ka)))
            print(f"  PA-MPJPE (head units): true masks {e_true2:.3f}, auto masks {e_auto:.3f} "
                  f"({100 * (e_auto / e_true2 - 1):+.1f}%) over {len(ka)} frames", flush=True)
            if args.degrade:
                for what, m in degraded(scene, auto_masks).items():
                    e, _ = pa_mpjpe(scene, m, ka)
                    print(f"    {what:<24} {e:.3f} ({100 * (e / e_true2 - 1):+.1f}%)", flush=True)
            if args.split_box:
                for what, box, pix in (("box true, pixels auto", true, auto_masks),
                                       ("box auto, pixels true", auto_masks, true)):
                    e = pa_mpjpe_split(scene, box, pix, ka)
                    print(f"    {what:<24} {e:.3f} ({100 * (e / e_true2 - 1):+.1f}%)", flush=True)
    print("\n| scene | " + " | ".join(args.methods.split(",")) + " |")
    print("|---|" + "---|" * len(args.methods.split(",")))
    for name in args.scenes.split(","):
        cells = [f"{s['iou']:.3f} ({s['kept']}/{s['shows']})" for n, _, _, s, _ in rows if n == name]
        print(f"| {name} | " + " | ".join(cells) + " |")
    if pose_rows:
        print("\n| scene | PA-MPJPE true masks | auto masks | change | frames |\n|---|---|---|---|---|")
        for name, et, ea, n in pose_rows:
            print(f"| {name} | {et:.3f} | {ea:.3f} | {100 * (ea / et - 1):+.1f}% | {n} |")
    print(f"\n{time.time() - t_all:.0f} s in all")


if __name__ == "__main__":
    main()
