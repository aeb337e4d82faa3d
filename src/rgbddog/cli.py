"""The `rgbddog` command line.

Every bad input ends in one line on stderr that names the problem and the
fix, exit code 2, and no file written (outputs go to a temp file, then a rename).
"""
from __future__ import annotations

import json
import os
import sys
from pathlib import Path

import click

from .errors import InputError


@click.group(context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(package_name="rgbddog")
def cli():
    """rgbddog: dog skeleton, pose and shape from depth images (after RGBD-Dog, CVPR 2020)."""


# ------------------------------------------------------------------ dog

@cli.group()
def dog():
    """Procedural dogs: breed presets, random dogs, export, gallery."""


@dog.command("list")
def dog_list():
    """Print the breed preset names, one per line."""
    from .body.params import PRESET_NAMES
    click.echo("\n".join(PRESET_NAMES))


@dog.command("random")
@click.option("--seed", type=int, required=True, help="Random seed: the same seed gives the same dog.")
@click.option("--out", type=click.Path(dir_okay=False), required=True, help="Parameters JSON to write.")
@click.option("--name", default=None, help="Name of the dog (default random_<seed>).")
def dog_random(seed, out, name):
    """Write the parameters of a new random dog."""
    from .body.params import random_params
    from .io.files import atomic_write_text
    params = random_params(seed, name)
    atomic_write_text(out, json.dumps(params.to_dict(), indent=2) + "\n")
    click.echo(f"wrote {out} ({params.name}, withers {params.withers_height:.2f} m)")


@dog.command("export")
@click.argument("dog_spec", metavar="NAME_OR_PARAMS_JSON")
@click.option("--out", "out_dir", type=click.Path(file_okay=False), required=True, help="Folder to write into.")
def dog_export(dog_spec, out_dir):
    """Write DIR/<name>.obj (neutral mesh), .bvh (neutral skeleton) and .npz (faces, weights, parents...)."""
    from .body.dog import make_dog
    from .body.params import load_params
    from .io.export import export_dog
    dog = make_dog(load_params(dog_spec))
    for path in export_dog(dog, Path(out_dir)):
        click.echo(f"wrote {path}")


@dog.command("gallery")
@click.option("--out", type=click.Path(dir_okay=False), required=True, help="PNG to write.")
def dog_gallery(out):
    """Draw every breed preset, shaded, side by side."""
    from .body.dog import make_dog
    from .body.params import PRESET_NAMES, preset
    from .io.files import atomic_write
    from .viz.gallery import gallery_png
    if not out.lower().endswith(".png"):
        raise InputError(f"--out '{out}' must be a .png file")
    dogs = []
    with click.progressbar(PRESET_NAMES, label="building dogs", file=sys.stderr) as names:
        for name in names:
            dogs.append(make_dog(preset(name)))
    png = gallery_png(dogs)
    atomic_write(out, lambda f: f.write(png))
    click.echo(f"wrote {out}")


# ------------------------------------------------------------------ shape model

@cli.group("shape-model")
def shape_model():
    """PCA shape model over dogs (mesh, bone offsets, neutral rotations)."""


@shape_model.command("build")
@click.option("--out", type=click.Path(dir_okay=False), required=True, help="Model file to write (.npz).")
@click.option("--random", "n_random", type=int, default=0, show_default=True,
              help="Random dogs to add to the breed presets.")
@click.option("--seed", type=int, default=0, show_default=True, help="First seed of the random dogs.")
@click.option("--exclude", multiple=True, help="A preset to leave out (repeat), e.g. the test split's dogs.")
def shape_model_build(out, n_random, seed, exclude):
    """Build the model from every breed preset (plus random dogs)."""
    from .body.dog import make_dog
    from .body.params import PRESET_NAMES, preset, random_params
    from .body.shape_model import build_shape_model
    if not out.endswith(".npz"):
        raise InputError(f"--out '{out}' must end in .npz")
    if n_random < 0:
        raise InputError("--random must be 0 or more")
    unknown = set(exclude) - set(PRESET_NAMES)
    if unknown:
        raise InputError(f"--exclude: unknown preset(s) {', '.join(sorted(unknown))}; see 'rgbddog dog list'")
    specs = [preset(n) for n in PRESET_NAMES if n not in exclude] + [random_params(seed + i) for i in range(n_random)]
    dogs = []
    with click.progressbar(specs, label="building dogs", file=sys.stderr) as items:
        for p in items:
            dogs.append(make_dog(p))
    model = build_shape_model(dogs)
    model.save(out)
    var = model.stddevs ** 2
    click.echo(f"wrote {out}: {len(dogs)} dogs, {len(var)} components, first 4 explain "
               f"{100 * var[:4].sum() / var.sum():.1f}% of the variance")


# ------------------------------------------------------------------ motion

@cli.group()
def motion():
    """Dog motion: import motion capture, generate actions, view BVH files."""


def _with_neutral_first(dog, m):
    """Prepend the neutral pose as frame 0, the dataset's convention."""
    import numpy as np
    from .io.bvh import Motion
    return Motion(m.offsets, np.concatenate([dog.neutral_quats[None], m.quats]),
                  np.concatenate([dog.offsets[0][None], m.root_pos]),
                  np.concatenate([np.zeros((1,) + m.translations.shape[1:]), m.translations]), m.frame_time)


def _progress_bar(label):
    bar = click.progressbar(length=1, label=label, file=sys.stderr)
    state = {"done": 0}

    def update(done, total):
        bar.length = total
        bar.update(done - state["done"])
        state["done"] = done
    return bar, update


@motion.command("import")
@click.argument("capture", type=click.Path(dir_okay=False))
@click.option("--dog", "dog_spec", default="captured", show_default=True,
              help="Target dog: a preset, a params JSON, or 'captured' (the captured dog's own proportions).")
@click.option("--out", type=click.Path(dir_okay=False), required=True, help="BVH to write (frame 0: neutral pose).")
def motion_import(capture, dog_spec, out):
    """Retarget a 27-joint motion capture (AI4Animation format) to a dog; prints the error last."""
    from .body.dog import make_dog
    from .body.params import load_params
    from .io.bvh import write_bvh
    from .motion.mocap import load_joint_positions
    from .motion.retarget import retarget_capture
    if not out.endswith(".bvh"):
        raise InputError(f"--out '{out}' must end in .bvh")
    positions = load_joint_positions(capture)
    target = None if dog_spec == "captured" else make_dog(load_params(dog_spec))
    bar, update = _progress_bar("retargeting")
    with bar:
        m, report, dog = retarget_capture(positions, target, progress=update)
    write_bvh(out, _with_neutral_first(dog, m))
    g = report.group_mean_mm
    click.echo(f"wrote {out}: {report.frames} frames for {dog.name}; foot skating {report.skating_mm:.2f} mm/frame, "
               f"floor penetration {report.penetration_mm:.1f} mm; per group Head {g['Head']:.1f}, Body {g['Body']:.1f}, "
               f"Tail {g['Tail']:.1f} mm")
    click.echo(f"retargeting error over mapped joints: mean {report.mean_mm:.1f} mm, max {report.max_mm:.1f} mm")


@motion.command("generate")
@click.argument("action")
@click.option("--dog", "dog_spec", required=True, help="A preset name or a params JSON.")
@click.option("--seconds", type=float, default=4.0, show_default=True)
@click.option("--seed", type=int, default=0, show_default=True)
@click.option("--speed", type=float, default=None, help="m/s (default: the action's usual speed for the dog's size).")
@click.option("--turn", type=float, default=0.0, show_default=True, help="Turning rate, degrees per second.")
@click.option("--out", type=click.Path(dir_okay=False), required=True, help="BVH to write (frame 0: neutral pose).")
def motion_generate(action, dog_spec, seconds, seed, speed, turn, out):
    """Generate an action: walk, trot, jump, poles, table, sit, lie_down, look_around, turn, shake, tail_wag."""
    from .body.dog import make_dog
    from .body.params import load_params
    from .io.bvh import write_bvh
    from .motion.generate import ActionSpec, generate
    if not out.endswith(".bvh"):
        raise InputError(f"--out '{out}' must end in .bvh")
    spec = ActionSpec(action, seconds, speed, turn, seed).validate()
    dog = make_dog(load_params(dog_spec))
    m, _ = generate(dog, spec)
    write_bvh(out, _with_neutral_first(dog, m))
    click.echo(f"wrote {out}: {action}, {m.num_frames} frames at {1 / m.frame_time:.0f} fps for {dog.name}")


@motion.command("view")
@click.argument("bvh", type=click.Path(dir_okay=False))
@click.option("--dog", "dog_spec", default=None, help="Preset or params JSON for the flesh (default: average dog).")
@click.option("--out", type=click.Path(dir_okay=False), required=True, help="GIF to write.")
@click.option("--max-frames", type=int, default=60, show_default=True)
def motion_view(bvh, dog_spec, out, max_frames):
    """Draw a BVH motion as a GIF: skinned mesh and skeleton. The skeleton is the file's own
    (frame 0, the neutral pose); --dog only shapes the flesh."""
    from .body.params import DogParams, load_params
    from .io.bvh import read_bvh
    from .io.files import atomic_write
    from .motion.bind import dog_for_motion
    from .viz.anim import motion_gif
    if not out.endswith(".gif"):
        raise InputError(f"--out '{out}' must end in .gif")
    params = load_params(dog_spec) if dog_spec else DogParams("dog")
    dog, shown = dog_for_motion(read_bvh(bvh), params)
    gif = motion_gif(dog, shown, max_frames=max_frames, title=Path(bvh).stem)
    atomic_write(out, lambda f: f.write(gif))
    click.echo(f"wrote {out}")


# ------------------------------------------------------------------ render

@cli.command("render")
@click.option("--dog", "dog_spec", required=True, help="Preset or params JSON for the flesh.")
@click.option("--motion", "motion_path", type=click.Path(dir_okay=False), required=True,
              help="BVH (frame 0 neutral), e.g. from 'rgbddog motion generate'.")
@click.option("--camera", default=None, help="kinect_v2 (default), azure_kinect, realsense_d435, or a JSON file.")
@click.option("--cam-pose", default="90,15,3", show_default=True,
              help="AZ,EL,DIST: degrees from the dog's initial heading (90 = its left), degrees up, metres.")
@click.option("--noise", type=click.Choice(["none", "kinect_v2", "structured_light"]), default="none", show_default=True,
              help="Sensor model: none (clean), kinect_v2 (axial, lateral, flying pixels, dropouts) or "
                   "structured_light (dot pattern, block matching, projector shadows; slow).")
@click.option("--seed", type=int, default=0, show_default=True, help="Noise seed.")
@click.option("--frames", default=None, help="START:STOP:STEP over the BVH frames (default: all).")
@click.option("--out", "out_dir", type=click.Path(file_okay=False), required=True)
def render(dog_spec, motion_path, camera, cam_pose, noise, seed, frames, out_dir):
    """Render depth and dog masks of a motion from a fixed camera, with the ground truth joints."""
    import numpy as np
    from .body.params import load_params
    from .body.rotations import quat_to_matrix
    from .io.bvh import read_bvh
    from .motion.bind import dog_for_motion
    from .render.camera import load_camera, orbit_pose
    from .render.sequence import parse_frames, render_sequence
    try:
        az, el, dist = (float(x) for x in cam_pose.split(","))
    except ValueError:
        raise InputError(f"--cam-pose '{cam_pose}' must be three numbers AZ,EL,DIST") from None
    cam = load_camera(camera)
    params = load_params(dog_spec)
    m = read_bvh(motion_path)
    idx = parse_frames(frames, m.num_frames)
    dog, m = dog_for_motion(m, params)
    fwd = quat_to_matrix(m.quats[0, 0]) @ np.array([0.0, 0.0, 1.0])
    heading = float(np.arctan2(fwd[0], fwd[2]))
    target = m.root_pos.mean(0)
    R, t = orbit_pose(target, heading, az, el, dist)
    bar, update = _progress_bar("rendering")
    with bar:
        n_in = render_sequence(dog, m, cam, R, t, idx, Path(out_dir), progress=update, noise=noise, seed=seed)
    if n_in == 0:
        click.echo("warning: the dog is never fully in view; move the camera (--cam-pose) further away", err=True)
    click.echo(f"wrote {len(idx)} frames to {out_dir} ({n_in} with every joint in view)")


# ------------------------------------------------------------------ dataset

@cli.group()
def dataset():
    """Synthetic training data: generate (resumable, sharded) and show."""


@dataset.command("generate")
@click.option("--config", "config_path", type=click.Path(dir_okay=False), required=True, help="Dataset config JSON.")
@click.option("--out", "out_dir", type=click.Path(file_okay=False), required=True)
@click.option("--workers", type=int, default=1, show_default=True, help="Local worker processes.")
@click.option("--shard", "shard_spec", default=None, help="i/N: build only this share of the shards (cluster arrays).")
def dataset_generate(config_path, out_dir, workers, shard_spec):
    """Render dogs x motions (x mirrors) x cameras into HDF5 shards; rerun to resume after a kill."""
    from .data.dataset import DatasetConfig, generate_dataset, select_shards
    cfg = DatasetConfig.from_file(config_path)
    shards = select_shards(len(cfg.units()), shard_spec)
    if workers < 1:
        raise InputError("--workers must be 1 or more")
    bar, update = _progress_bar("shards")
    with bar:
        counts = generate_dataset(cfg, Path(out_dir), shards, workers, progress=update)
    click.echo(f"{out_dir}: {counts['built']} shards built, {counts['skipped_finished']} already finished "
               f"(of {counts['shards']} for this run)")


@dataset.command("show")
@click.argument("data_dir", type=click.Path(file_okay=False))
@click.option("--index", type=int, default=0, show_default=True)
@click.option("--out", type=click.Path(dir_okay=False), required=True, help="PNG to write.")
def dataset_show(data_dir, index, out):
    """Draw one sample: the network's input crop with its joints and one heatmap."""
    import io
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np
    from .body.skeleton import PARENTS
    from .data.dataset import load_sample
    from .data.targets import heatmaps
    from .io.files import atomic_write
    if index < 0:
        raise InputError("--index must be 0 or more")
    s = load_sample(Path(data_dir), index)
    j = s["j256"]
    fig, ax = plt.subplots(1, 2, figsize=(9, 4.5))
    d = s["depth"].astype(float)
    ax[0].imshow(np.where(d > 0, d, np.nan), cmap="viridis")
    for c, p in enumerate(PARENTS):
        if p >= 0:
            ax[0].plot(j[[p, c], 0], j[[p, c], 1], color="r", lw=0.8)
    ax[0].set_title(f"{s['dog']} {s['action']}{' (mirrored)' if s['mirrored'] else ''}, frame {s['frame']}")
    size = s["depth"].shape[0]
    ax[1].imshow(heatmaps(j, size, size // 4).reshape(43, 3, size // 4, size // 4)[:, 0].max(0), cmap="magma")
    ax[1].set_title("xy heatmaps (max over joints)")
    for a in ax:
        a.set_axis_off()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=80)
    atomic_write(out, lambda f: f.write(buf.getvalue()))
    click.echo(f"wrote {out}")


# ------------------------------------------------------------------ network

# the shipped models (models/ in a source checkout); RGBDDOG_MODEL, _PRIOR, _SHAPE_MODEL override them
MODELS_DIR = Path(__file__).resolve().parents[2] / "models"
DEFAULT_MODEL = Path(os.environ.get("RGBDDOG_MODEL", MODELS_DIR / "rgbddog_cpu_medium.safetensors"))
DEFAULT_PRIOR = Path(os.environ.get("RGBDDOG_PRIOR", MODELS_DIR / "rgbddog_prior.npz"))
DEFAULT_SHAPE_MODEL = Path(os.environ.get("RGBDDOG_SHAPE_MODEL", MODELS_DIR / "rgbddog_shape_model.npz"))
DEFAULT_REFINE = "prior+mesh"   # the best measured refinement (docs/prior.md)


@cli.command("train")
@click.option("--data", "data_dir", type=click.Path(file_okay=False), required=True, help="Dataset (rgbddog dataset generate).")
@click.option("--out", "out_dir", type=click.Path(file_okay=False), required=True, help="Run folder (rerun to resume).")
@click.option("--model", "model_name", default="cpu_small", show_default=True, help="paper | cpu_small | cpu_medium")
@click.option("--steps", type=int, default=12000, show_default=True)
@click.option("--batch-size", type=int, default=16, show_default=True)
@click.option("--lr", type=float, default=1e-3, show_default=True)
@click.option("--minutes", type=float, default=0.0, help="Stop with a checkpoint after this long (0 = no limit).")
@click.option("--seed", type=int, default=0, show_default=True)
@click.option("--device", default="auto", show_default=True, help="auto (CUDA if present), cpu, cuda:0 ...")
@click.option("--warmup-steps", type=int, default=200, show_default=True)
@click.option("--coord-weight", type=float, default=0.0, show_default=True,
              help="Weight of the local soft-argmax L1 added to the heatmap MSE (0 = the paper's loss alone).")
@click.option("--init-from", type=click.Path(dir_okay=False), default="",
              help="Start a new run from these weights (fine-tuning); the schedule starts at step 0.")
def train_cmd(data_dir, out_dir, model_name, steps, batch_size, lr, minutes, seed, device, warmup_steps, coord_weight,
              init_from):
    """Train the stacked hourglass on a dataset; resumable (kill, rerun, it continues). Several GPUs:
    torchrun --nproc_per_node N -m rgbddog.net.train --data ... --out ..."""
    from .net.model import HourglassConfig
    from .net.train import TrainConfig, train
    HourglassConfig.named(model_name)
    if steps < 1 or batch_size < 1 or lr <= 0 or warmup_steps < 0 or coord_weight < 0:
        raise InputError("--steps and --batch-size must be >= 1, --lr > 0, --warmup-steps and --coord-weight >= 0")
    path = train(TrainConfig(data=data_dir, out=out_dir, model=model_name, steps=steps, batch_size=batch_size,
                             lr=lr, minutes=minutes, seed=seed, device=device, warmup_steps=warmup_steps,
                             coord_weight=coord_weight, init_from=init_from))
    click.echo(f"wrote {path}")


def _parse_scales(text: str) -> tuple:
    """'0.9,1.0,1.1' -> (0.9, 1.0, 1.1); a one-line InputError for anything but zooms in [0.5, 2]."""
    try:
        scales = tuple(float(v) for v in text.split(","))
    except ValueError:
        scales = ()
    if not scales or not all(0.5 <= v <= 2.0 for v in scales):
        raise InputError(f"--scales '{text}' is not a comma-separated list of zooms between 0.5 and 2 "
                         "(e.g. 0.9,1.0,1.1, or 1 for none)")
    return scales


@cli.command("predict")
@click.argument("input_path", type=click.Path())
@click.option("--out", "out_dir", type=click.Path(file_okay=False), required=True)
@click.option("--intrinsics", default=None, help="Camera JSON or sensor name (default: INPUT/intrinsics.json).")
@click.option("--model", "model_path", type=click.Path(dir_okay=False), default=None,
              help="Weights (.safetensors or a training ckpt.pt); default: the shipped CPU model.")
@click.option("--decoder", type=click.Choice(["soft", "paper"]), default="soft", show_default=True,
              help="soft: sub-pixel soft-argmax (measured better); paper: argmax + quarter-pixel offset.")
@click.option("--flip/--no-flip", default=True, show_default=True,
              help="Average with the mirrored crop (test-time augmentation, 2x the network time).")
@click.option("--scales", default="0.9,1.0,1.1", show_default=True,
              help="Crop zooms to average over (test-time augmentation, one network pass each); '1' for none.")
@click.option("--side-check/--no-side-check", default=True, show_default=True,
              help="Exchange left/right leg chains the network put on the wrong side of the body.")
@click.option("--refine", "refine_mode", type=click.Choice(["none", "prior", "prior+mesh"]), default=DEFAULT_REFINE,
              show_default=True, help="prior: fit the H-GPLVM pose prior to the network's joints; prior+mesh: also "
              "align the dog's mesh to the depth points (see docs/prior.md for the measured choice).")
@click.option("--shape", default="estimate", show_default=True,
              help="The dog's shape for --refine: 'estimate' (from the predicted bone lengths), a preset or a params JSON.")
@click.option("--prior", "prior_path", type=click.Path(dir_okay=False), default=None, help="Pose prior npz (default: shipped).")
@click.option("--warm-start/--no-warm-start", default=False, show_default=True,
              help="Fit frames in order, each from the previous one (else all frames independently, batched).")
@click.option("--temporal", type=float, default=0.5, show_default=True,
              help="Weight of the temporal smoothness term between consecutive frames (0 for unrelated frames).")
@click.option("--fps", type=float, default=30.0, show_default=True, help="Frame rate written to skeleton.bvh.")
@click.option("--meshes/--no-meshes", default=True, show_default=True, help="With --refine: write meshes/NNNNNN.obj.")
@click.option("--overlays/--no-overlays", default=True, show_default=True, help="Write overlays/NNNNNN.png.")
@click.option("--video", default=None, help="Also write the overlays as a video: a .mp4 (needs rgbddog[video]) or .gif "
              "file name, relative to --out; frames at --fps.")
def predict_cmd(input_path, out_dir, intrinsics, model_path, decoder, flip, scales, side_check, refine_mode, shape, prior_path,
                warm_start, temporal, fps, meshes, overlays, video):
    """Depth frames -> 3D joints (camera frame, metres) as joints3d.csv, 2D joints as joints2d.csv, overlays;
    with --refine also the fitted skeleton.bvh, the animated dog animation.glb, meshes/ and shape.json.

    INPUT is a folder as 'rgbddog render' writes (depth/, optional mask/, intrinsics.json) or one
    16-bit depth PNG with --intrinsics. Without masks the dog is found from the depth (floor removal)."""
    import numpy as np
    from .io.files import atomic_write, atomic_write_text
    from .io.frames import list_frames, read_depth_png, read_mask_png
    from .io.joints_csv import write_joints2d, write_joints3d
    from .io.segment import mask_from_depth
    from .net.infer import predict_frames
    from .net.model import load_model
    from .render.camera import project
    from .viz.overlay import check_video_path, overlay_image, write_video
    if fps <= 0 or temporal < 0:
        raise InputError("--fps must be > 0 and --temporal >= 0")
    scales = _parse_scales(scales)
    if video:
        check_video_path(video)
    cam, files = list_frames(input_path, intrinsics)
    model = load_model(model_path or DEFAULT_MODEL)
    prior = None
    if refine_mode != "none":                      # fail on a bad prior or shape before the long work
        from .prior.pose_prior import load_prior
        prior = load_prior(prior_path or DEFAULT_PRIOR)
        if shape != "estimate":
            from .body.params import load_params
            load_params(shape)
    out = Path(out_dir)
    by_frame = {f.frame: f for f in files}
    bar, update = _progress_bar("frames")
    with bar:
        pred = predict_frames(model, cam, files, decoder, flip=flip, scales=scales, side_check=side_check,
                              progress=update)
    joints, uv, extra = pred.joints_cam, pred.uv, None
    if refine_mode != "none":
        from dataclasses import replace
        from .refine.fit import FitConfig
        from .refine.mesh_align import depth_cloud
        from .refine.sequence import choose_dog, refine, write_animation_glb, write_meshes, write_skeleton_bvh
        dog, coeffs = choose_dog(shape, pred.joints_cam, DEFAULT_SHAPE_MODEL)
        K = (cam.fx, cam.fy, cam.cx, cam.cy)
        clouds = None
        if refine_mode == "prior+mesh":
            clouds = []
            for fr in pred.frames:
                d = read_depth_png(by_frame[fr].depth)
                m = read_mask_png(by_frame[fr].mask, d.shape) if by_frame[fr].mask else mask_from_depth(d, *K)
                clouds.append(depth_cloud(d, m, K))
        cfg = replace(FitConfig(), warm_start=warm_start, temporal=temporal)
        bar, update = _progress_bar(f"fitting ({refine_mode})")
        with bar:
            fit = refine(pred.joints_cam, pred.uv, K, dog, prior, refine_mode, clouds, cfg, progress=update)
        write_joints3d(out / "joints3d_network.csv", pred.frames, pred.joints_cam, pred.score)
        joints = np.where(fit.flagged[:, None, None], pred.joints_cam, fit.joints_cam)
        uv = np.where(fit.flagged[:, None, None], pred.uv, project(joints, cam))
        extra = {"fit_loss": fit.loss, "flagged": fit.flagged.astype(int)}
        write_skeleton_bvh(out / "skeleton.bvh", dog, fit, 1.0 / fps)
        write_animation_glb(out / "animation.glb", dog, fit, 1.0 / fps)
        n_mesh = write_meshes(out / "meshes", dog, fit, pred.frames) if meshes else 0
        atomic_write_text(out / "shape.json", json.dumps({
            "shape": shape, "coefficients": None if coeffs is None else [float(c) for c in coeffs],
            "bone_lengths_m": [float(b) for b in dog.bone_lengths]}, indent=1) + "\n")
        for fr in pred.frames[fit.flagged]:
            click.echo(f"frame {fr}: prediction unusable (NaN or collapsed joints), not refined; flagged in joints3d.csv",
                       err=True)
    write_joints3d(out / "joints3d.csv", pred.frames, joints, pred.score, extra)
    write_joints2d(out / "joints2d.csv", pred.frames, uv, pred.score, pred.mask_area)
    def overlay_images():          # each overlay drawn once, for the PNGs and the video
        for k, fr in enumerate(pred.frames):
            img = overlay_image(read_depth_png(by_frame[fr].depth), uv[k])
            if overlays:
                atomic_write(out / "overlays" / f"{fr:06d}.png", lambda fh: img.save(fh, format="PNG"))
            yield img
    if video:
        write_video(out / video, overlay_images(), fps)
    elif overlays:
        for _ in overlay_images():
            pass
    if pred.skipped:
        atomic_write_text(out / "skipped.csv", "frame,reason\n" + "".join(
            f"{fr},\"{r.replace(chr(34), chr(39))}\"\n" for fr, r in pred.skipped))
        for fr, r in pred.skipped:
            click.echo(f"skipped frame {fr}: {r}", err=True)
    written = ["joints3d.csv", "joints2d.csv"] + (["overlays/"] if overlays else []) + ([video] if video else [])
    if refine_mode != "none":
        written += ["joints3d_network.csv", "skeleton.bvh", "animation.glb", "shape.json"] + ([f"meshes/ ({n_mesh} OBJ)"] if meshes else [])
    click.echo(f"wrote {out}/{', '.join(written)} for {len(pred.frames)} frames"
               f"{f' ({len(pred.skipped)} skipped, see skipped.csv)' if pred.skipped else ''}")


@cli.command("evaluate")
@click.option("--pred", "pred_dir", type=click.Path(file_okay=False), required=True, help="Folder written by predict.")
@click.option("--gt", "gt_path", type=click.Path(dir_okay=False), required=True, help="gt.csv (rgbddog render).")
@click.option("--name", default=None, help="Dog name for the table (default: the gt folder's name).")
@click.option("--method", default=None, help="Method name for the table (default: network, or refined).")
def evaluate_cmd(pred_dir, gt_path, name, method):
    """Compare predictions with ground truth: the paper's table (MPJPE, PA-MPJPE, PCK) and metrics.json.
    When predict refined the joints, the network's own joints (joints3d_network.csv) get a row too."""
    import numpy as np
    from .eval.metrics import format_table, metrics_2d, metrics_3d
    from .io.files import atomic_write_text
    from .io.joints_csv import read_gt, read_joints2d, read_joints3d
    pred_dir = Path(pred_dir)
    f3, j3, _ = read_joints3d(pred_dir / "joints3d.csv")
    f2, uv, _, area = read_joints2d(pred_dir / "joints2d.csv")
    fg, _, jg, uvg = read_gt(gt_path)
    common = np.intersect1d(f3, fg)
    if len(common) == 0:
        raise InputError(f"no frame of {pred_dir}/joints3d.csv is in {gt_path}: are they the same sequence?")
    i3, i2, ig = (np.searchsorted(f, common) for f in (f3, f2, fg))
    table = metrics_3d(j3[i3], jg[ig]) | metrics_2d(uv[i2], uvg[ig], area[i2])
    name = name or Path(gt_path).resolve().parent.name
    rows, result = [], {}
    net_path = pred_dir / "joints3d_network.csv"
    if net_path.is_file():
        fn, jn, _ = read_joints3d(net_path)
        result["network"] = metrics_3d(jn[np.searchsorted(fn, common)], jg[ig])
        rows.append((name, "network", result["network"]))
    method = method or ("refined" if rows else "network")
    rows.append((name, method, table))
    click.echo(format_table(rows))
    click.echo(f"{len(common)} frames; 3D metrics in head units (head bone = 2), PCK 2D at 0.05 sqrt(mask area)")
    atomic_write_text(pred_dir / "metrics.json", json.dumps({"dog": name, "method": method, "frames": int(len(common)),
                                                             "metrics": table} | result, indent=2) + "\n")
    click.echo(f"wrote {pred_dir / 'metrics.json'}")


# ------------------------------------------------------------------ prior

@cli.group()
def prior():
    """Pose prior: the paper's hierarchical GPLVM over joint rotations."""


@prior.command("train")
@click.option("--motions", "motion_paths", multiple=True, type=click.Path(dir_okay=False), required=True,
              help="BVH files (repeat the option), e.g. from 'motion import' and 'motion generate'.")
@click.option("--out", type=click.Path(dir_okay=False), required=True, help=".npz to write.")
@click.option("--max-poses", type=int, default=400, show_default=True, help="Subsample to this many poses.")
@click.option("--iters", type=int, default=300, show_default=True)
@click.option("--no-mirror", is_flag=True, help="Do not add the mirror image of every pose.")
@click.option("--seed", type=int, default=0, show_default=True)
def prior_train(motion_paths, out, max_poses, iters, no_mirror, seed):
    """Fit the H-GPLVM pose prior to motions (mirrored, near-duplicates removed) and save it as npz."""
    import time
    from .io.bvh import read_bvh
    from .prior.pose_prior import build_prior, pose_rows_from_motions, read_back_error_mm, save_prior
    if not out.endswith(".npz"):
        raise InputError(f"--out '{out}' must end in .npz")
    if max_poses < 10 or iters < 1:
        raise InputError("--max-poses must be >= 10 and --iters >= 1")
    motions = [read_bvh(p) for p in motion_paths]
    quats, trans = pose_rows_from_motions(motions, mirror=not no_mirror)
    t0 = time.time()
    bar = click.progressbar(length=iters, label="fitting H-GPLVM", file=sys.stderr)
    with bar:
        model = build_prior(quats, trans, max_poses, iters, seed, progress=lambda k, n, loss: bar.update(1))
    save_prior(model, out)
    # sanity: the training poses read back through the tree, as joints of the first motion's skeleton
    n, err_mm = len(model.rows), read_back_error_mm(model, motions[0].offsets)
    click.echo(f"wrote {out}: {n} of {len(quats)} distinct poses, fitted in {time.time() - t0:.0f} s; "
               f"training poses read back within {err_mm:.1f} mm (mean joint error)")


@prior.command("samples")
@click.option("--prior", "prior_path", type=click.Path(dir_okay=False), default=None, help="Prior npz (default: shipped).")
@click.option("--dog", "dog_spec", default="beagle", show_default=True, help="Preset or params JSON to pose.")
@click.option("-n", "count", type=int, default=12, show_default=True)
@click.option("--seed", type=int, default=0, show_default=True)
@click.option("--out", type=click.Path(dir_okay=False), required=True, help="PNG to write.")
def prior_samples(prior_path, dog_spec, count, seed, out):
    """Draw poses sampled from the prior's root latent space, decoded down the tree, as a PNG."""
    from .body.dog import make_dog
    from .body.params import load_params
    from .io.files import atomic_write
    from .prior.pose_prior import load_prior
    from .viz.prior_plot import prior_samples_png
    if not out.endswith(".png") or not 1 <= count <= 64:
        raise InputError("--out must end in .png and -n be 1..64")
    png = prior_samples_png(load_prior(prior_path or DEFAULT_PRIOR), make_dog(load_params(dog_spec)), count, seed=seed)
    atomic_write(out, lambda f: f.write(png))
    click.echo(f"wrote {out}: {count} poses from the prior's root latent space")


def main(argv=None):
    """Entry point: click, with our input errors as one line and exit code 2."""
    try:
        cli.main(args=argv, prog_name="rgbddog", standalone_mode=False)
    except click.exceptions.Abort:
        click.echo("aborted", err=True)
        sys.exit(130)
    except click.ClickException as e:       # bad options: click's own message
        e.show()
        sys.exit(2 if isinstance(e, click.UsageError) else e.exit_code)
    except InputError as e:
        click.echo(f"error: {e}", err=True)
        sys.exit(2)
    except OSError as e:                      # cannot read or write a path the user gave
        click.echo(f"error: {e.strerror or e} ({e.filename}); check the path and its permissions", err=True)
        sys.exit(2)
    except SystemExit:
        raise


if __name__ == "__main__":
    main()
