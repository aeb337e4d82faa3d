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
from .net.config import DECODER_NAMES
from .pipeline.config import PredictConfig, parse_scales
from .refine.config import REFINE_MODES
from .render import NOISE_MODELS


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
    from .files import atomic_write_text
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
    from .files import atomic_write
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
    from .motion.bind import with_neutral_first
    from .motion.mocap import load_joint_positions
    from .motion.retarget import retarget_capture
    if not out.endswith(".bvh"):
        raise InputError(f"--out '{out}' must end in .bvh")
    positions = load_joint_positions(capture)
    target = None if dog_spec == "captured" else make_dog(load_params(dog_spec))
    bar, update = _progress_bar("retargeting")
    with bar:
        m, report, dog = retarget_capture(positions, target, progress=update)
    write_bvh(out, with_neutral_first(dog, m))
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
    from .motion.bind import with_neutral_first
    from .motion.generate import ActionSpec, generate
    if not out.endswith(".bvh"):
        raise InputError(f"--out '{out}' must end in .bvh")
    spec = ActionSpec(action, seconds, speed, turn, seed).validate()
    dog = make_dog(load_params(dog_spec))
    m, _ = generate(dog, spec)
    write_bvh(out, with_neutral_first(dog, m))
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
    from .files import atomic_write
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
@click.option("--noise", type=click.Choice(NOISE_MODELS), default="none", show_default=True,
              help="Sensor model: none (clean), kinect_v2 (axial, lateral, flying pixels, dropouts) or "
                   "structured_light (dot pattern, block matching, projector shadows; slow).")
@click.option("--seed", type=int, default=0, show_default=True, help="Noise seed.")
@click.option("--frames", default=None, help="START:STOP:STEP over the BVH frames (default: all).")
@click.option("--out", "out_dir", type=click.Path(file_okay=False), required=True)
def render(dog_spec, motion_path, camera, cam_pose, noise, seed, frames, out_dir):
    """Render depth and dog masks of a motion from a fixed camera, with the ground truth joints."""
    from .render.sequence import render_motion_file
    bar, update = _progress_bar("rendering")
    with bar:
        n, n_in = render_motion_file(dog_spec, motion_path, Path(out_dir), camera, cam_pose, frames, noise, seed,
                                     progress=update)
    if n_in == 0:
        click.echo("warning: the dog is never fully in view; move the camera (--cam-pose) further away", err=True)
    click.echo(f"wrote {n} frames to {out_dir} ({n_in} with every joint in view)")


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
    from .data.dataset import load_sample
    from .files import atomic_write
    from .viz.dataset_plot import sample_png
    if index < 0:
        raise InputError("--index must be 0 or more")
    png = sample_png(load_sample(Path(data_dir), index))
    atomic_write(out, lambda f: f.write(png))
    click.echo(f"wrote {out}")


# ------------------------------------------------------------------ network

def _train_options() -> list:
    """One option per TrainConfig field: `batch_size` -> --batch-size, the type of its default, booleans as
    --augment/--no-augment, the help from the field's metadata; a field without a default is required."""
    from dataclasses import MISSING, fields
    from .net.config import TrainConfig
    options = []
    for f in fields(TrainConfig):
        flag = "--" + f.name.replace("_", "-")
        if f.default is MISSING:
            options.append(click.Option([f.name, flag], type=str, required=True, help=f.metadata["help"]))
        elif isinstance(f.default, bool):
            options.append(click.Option([f.name, f"{flag}/--no-{flag[2:]}"], default=f.default, show_default=True,
                                        help=f.metadata["help"]))
        else:
            options.append(click.Option([f.name, flag], type=type(f.default), default=f.default, show_default=True,
                                        help=f.metadata["help"]))
    return options


@cli.command("train", params=_train_options())
def train_cmd(**options):
    """Train the stacked hourglass on a dataset; resumable (kill, rerun, it continues). The options are
    net.config.TrainConfig's fields. Several GPUs (DDP):

    \b
    torchrun --nproc_per_node N -m rgbddog train --data ... --out ..."""
    from .net.config import TrainConfig
    cfg = TrainConfig(**options).validate()        # a bad option fails here, before torch is imported
    from .net.train import train
    path = train(cfg)
    if int(os.environ.get("RANK", "0")) == 0:       # under torchrun only rank 0 writes the model
        click.echo(f"wrote {path}")


class _Scales(click.ParamType):
    """'0.9,1.0,1.1' -> (0.9, 1.0, 1.1) (pipeline.config.parse_scales)."""
    name = "ZOOMS"

    def convert(self, value, param, ctx):
        return value if isinstance(value, tuple) else parse_scales(value)


class _StageBars:
    """One progress bar per pipeline stage, on stderr: `update(stage, done, total)`."""

    def __init__(self):
        self.stage, self.bar, self.done = None, None, 0

    def update(self, stage, done, total):
        if stage != self.stage:
            self.close()
            self.stage, self.done = stage, 0
            self.bar = click.progressbar(length=total, label=stage, file=sys.stderr)
            self.bar.__enter__()
        self.bar.update(done - self.done)
        self.done = done

    def close(self):
        if self.bar is not None:
            self.bar.__exit__(None, None, None)
            self.bar = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


_PREDICT = PredictConfig()      # the option defaults are the library's


@cli.command("predict")
@click.argument("input_path", type=click.Path())
@click.option("--out", "out_dir", type=click.Path(file_okay=False), required=True)
@click.option("--intrinsics", default=None, help="Camera JSON or sensor name (default: INPUT/intrinsics.json).")
@click.option("--model", "model_path", type=click.Path(dir_okay=False), default=None,
              help="Weights (.safetensors or a training ckpt.pt); default: the shipped CPU model.")
@click.option("--decoder", type=click.Choice(DECODER_NAMES), default=_PREDICT.decoder, show_default=True,
              help="soft: sub-pixel soft-argmax (measured better); paper: argmax + quarter-pixel offset.")
@click.option("--flip/--no-flip", default=_PREDICT.flip, show_default=True,
              help="Average with the mirrored crop (test-time augmentation, 2x the network time).")
@click.option("--scales", type=_Scales(), default=",".join(f"{v:g}" for v in _PREDICT.scales), show_default=True,
              help="Crop zooms to average over (test-time augmentation, one network pass each); '1' for none.")
@click.option("--side-check/--no-side-check", default=_PREDICT.side_check, show_default=True,
              help="Exchange left/right leg chains the network put on the wrong side of the body.")
@click.option("--refine", "refine_mode", type=click.Choice(REFINE_MODES), default=_PREDICT.refine,
              show_default=True, help="prior: fit the H-GPLVM pose prior to the network's joints; prior+mesh: also "
              "align the dog's mesh to the depth points (see docs/prior.md for the measured choice).")
@click.option("--shape", default=_PREDICT.shape, show_default=True,
              help="The dog's shape for --refine: 'estimate' (from the predicted bone lengths), a preset or a params JSON.")
@click.option("--prior", "prior_path", type=click.Path(dir_okay=False), default=None, help="Pose prior npz (default: shipped).")
@click.option("--warm-start/--no-warm-start", default=_PREDICT.warm_start, show_default=True,
              help="Fit frames in order, each from the previous one (else all frames independently, batched).")
@click.option("--temporal", type=float, default=_PREDICT.temporal, show_default=True,
              help="Weight of the temporal smoothness term between consecutive frames (0 for unrelated frames).")
@click.option("--fps", type=float, default=_PREDICT.fps, show_default=True,
              help="Frame rate written to skeleton.bvh, animation.glb and the video.")
@click.option("--meshes/--no-meshes", default=True, show_default=True, help="With --refine: write meshes/NNNNNN.obj.")
@click.option("--overlays/--no-overlays", default=True, show_default=True, help="Write overlays/NNNNNN.png.")
@click.option("--video", default=None, help="Also write the overlays as a video: a .mp4 (needs rgbddog[video]) or .gif "
              "file name, relative to --out; frames at --fps.")
def predict_cmd(input_path, out_dir, intrinsics, model_path, decoder, flip, scales, side_check, refine_mode, shape,
                prior_path, warm_start, temporal, fps, meshes, overlays, video):
    """Depth frames -> 3D joints (camera frame, metres) as joints3d.csv, 2D joints as joints2d.csv, overlays;
    with --refine also the fitted skeleton.bvh, the animated dog animation.glb, meshes/ and shape.json.

    INPUT is a folder as 'rgbddog render' writes (depth/, optional mask/, intrinsics.json) or one
    16-bit depth PNG with --intrinsics. Without masks the dog is found from the depth (floor removal)."""
    from .pipeline import predict
    from .viz.overlay import check_video_path
    options = dict(decoder=decoder, flip=flip, scales=scales, side_check=side_check, refine=refine_mode, shape=shape,
                   warm_start=warm_start, temporal=temporal, fps=fps)
    PredictConfig(**options).validate()               # bad options fail before any frame is read
    if video:
        check_video_path(video)
    with _StageBars() as bars:
        pred = predict(input_path, intrinsics, model=model_path, prior=prior_path, progress=bars.update, **options)
    for fr in pred.frames[pred.flagged]:
        click.echo(f"frame {fr}: prediction unusable (NaN or collapsed joints), not refined; flagged in joints3d.csv",
                   err=True)
    written = pred.save(Path(out_dir), meshes=meshes, overlays=overlays, video=video)
    for fr, r in pred.skipped:
        click.echo(f"skipped frame {fr}: {r}", err=True)
    written = [w for w in written if w != "skipped.csv"]
    click.echo(f"wrote {out_dir}/{', '.join(written)} for {len(pred.frames)} frames"
               f"{f' ({len(pred.skipped)} skipped, see skipped.csv)' if pred.skipped else ''}")


@cli.command("evaluate")
@click.option("--pred", "pred_dir", type=click.Path(file_okay=False), required=True, help="Folder written by predict.")
@click.option("--gt", "gt_path", type=click.Path(dir_okay=False), required=True, help="gt.csv (rgbddog render).")
@click.option("--name", default=None, help="Dog name for the table (default: the gt folder's name).")
@click.option("--method", default=None, help="Method name for the table (default: network, or refined).")
def evaluate_cmd(pred_dir, gt_path, name, method):
    """Compare predictions with ground truth: the paper's table (MPJPE, PA-MPJPE, PCK) and metrics.json.
    When predict refined the joints, the network's own joints (joints3d_network.csv) get a row too."""
    from .eval.evaluate import evaluate_prediction, write_metrics
    table, metrics = evaluate_prediction(pred_dir, gt_path, name, method)
    click.echo(table)
    click.echo(f"{metrics['frames']} frames; 3D metrics in head units (head bone = 2), PCK 2D at 0.05 sqrt(mask area)")
    click.echo(f"wrote {write_metrics(pred_dir, metrics)}")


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
    from .files import atomic_write
    from .prior.pose_prior import load_prior
    from .shipped import prior_path as shipped_prior_path
    from .viz.prior_plot import prior_samples_png
    if not out.endswith(".png") or not 1 <= count <= 64:
        raise InputError("--out must end in .png and -n be 1..64")
    png = prior_samples_png(load_prior(prior_path or shipped_prior_path()), make_dog(load_params(dog_spec)), count, seed=seed)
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
