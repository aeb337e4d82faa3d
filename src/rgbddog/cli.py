"""The `rgbddog` command line: parse options, call the library, print.

Every bad input ends in one line on stderr that names the problem and the fix, exit code 2, and no
file written (outputs go to a temp file, then a rename). Options that mirror a config dataclass
(`TrainConfig`, `PredictConfig`) are built from its fields, so the library's defaults are the CLI's.
Only torch-free modules are imported here at load; the commands import the rest, so `--help` is fast.
"""
from __future__ import annotations

import os
import sys
from dataclasses import MISSING, fields
from pathlib import Path

import click
from click.core import ParameterSource

from .errors import InputError
from .io.tracks import FORMATS as TRACK_FORMATS, UNITS as TRACK_UNITS
from .pipeline.config import PredictConfig, parse_scales
from .render import NOISE_MODELS


@click.group(context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(package_name="rgbddog")
def cli():
    """rgbddog: dog skeleton, pose and shape from depth images (after RGBD-Dog, CVPR 2020)."""


# ------------------------------------------------------------------ helpers

class _Progress:
    """Progress bars on stderr, one per stage: `bar(label)` -> a callback (done, total); `update(stage, done,
    total)` for callers that name their stages (rgbddog.predict)."""

    def __init__(self):
        self.stage, self.bar_, self.done = None, None, 0

    def update(self, stage, done, total):
        if stage != self.stage:
            self.close()
            self.stage, self.done = stage, 0
            self.bar_ = click.progressbar(length=total, label=stage, file=sys.stderr)
            self.bar_.__enter__()
        self.bar_.length = total
        self.bar_.update(done - self.done)
        self.done = done

    def bar(self, label):
        return lambda done, total: self.update(label, done, total)

    def close(self):
        if self.bar_ is not None:
            self.bar_.__exit__(None, None, None)
            self.bar_ = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


class _Zooms(click.ParamType):
    """'0.9,1.0,1.1' -> (0.9, 1.0, 1.1) (pipeline.config.parse_scales)."""
    name = "ZOOMS"

    def convert(self, value, param, ctx):
        return value if isinstance(value, tuple) else parse_scales(value)


def _config_options(config_cls) -> list:
    """One option per field of a config dataclass: `batch_size` -> --batch-size, the type of its default
    (choices and help from the field's metadata), booleans as --flag/--no-flag; no default = required."""
    options = []
    for f in fields(config_cls):
        flag, help_ = "--" + f.name.replace("_", "-"), f.metadata["help"]
        if f.default is MISSING:
            options.append(click.Option([f.name, flag], type=str, required=True, help=help_))
        elif isinstance(f.default, bool):
            options.append(click.Option([f.name, f"{flag}/--no-{flag[2:]}"], default=f.default, show_default=True,
                                        help=help_))
        elif isinstance(f.default, tuple):
            options.append(click.Option([f.name, flag], type=_Zooms(), show_default=True, help=help_,
                                        default=",".join(f"{v:g}" for v in f.default)))
        else:
            kind = click.Choice(f.metadata["choices"]) if "choices" in f.metadata else f.metadata.get("type", type(f.default))
            options.append(click.Option([f.name, flag], type=kind, default=f.default, show_default=True, help=help_))
    return options


def _out_file(out: str, suffix: str) -> str:
    if not out.lower().endswith(suffix):
        raise InputError(f"--out '{out}' must end in {suffix}")
    return out


def _write(out: str, data: bytes, note: str = "") -> None:
    from .files import atomic_write
    atomic_write(out, lambda f: f.write(data))
    click.echo(f"wrote {out}{note}")


_OUT_FILE = dict(type=click.Path(dir_okay=False), required=True)


def _rgb_options(command):
    """--rgb-model, --rgb-class, --color-camera (segment.rgb; docs/rgb_masks.md), for predict and segment."""
    command = click.option("--color-camera", type=click.Path(dir_okay=False), default=None,
                           help="With --rgb-model: the colour camera and its pose to the depth camera (JSON/YAML with "
                           "R_depth_to_color, t_depth_to_color, or an Azure calibration.json); default: the "
                           "recording's own.")(command)
    command = click.option("--rgb-class", type=int, default=None, help="With --rgb-model: the dog's class index in "
                           "the model's output (12 in Pascal VOC, 16 in COCO's 80 classes; docs/rgb_masks.md).")(command)
    return click.option("--rgb-model", type=click.Path(dir_okay=False), default=None,
                        help="An ONNX segmentation model run on the recording's colour images; its dog mask, "
                        "registered to the depth, replaces depth segmentation (pip install 'rgbddog[rgb]').")(command)
_OUT_DIR = dict(type=click.Path(file_okay=False), required=True)


# ------------------------------------------------------------------ dog and shape model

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
@click.option("--out", **_OUT_FILE, help="Parameters JSON to write.")
@click.option("--name", default=None, help="Name of the dog (default random_<seed>).")
def dog_random(seed, out, name):
    """Write the parameters of a new random dog."""
    import json
    from .body.params import random_params
    params = random_params(seed, name)
    _write(out, (json.dumps(params.to_dict(), indent=2) + "\n").encode(),
           f" ({params.name}, withers {params.withers_height:.2f} m)")


@dog.command("export")
@click.argument("dog_spec", metavar="NAME_OR_PARAMS_JSON")
@click.option("--out", "out_dir", **_OUT_DIR, help="Folder to write into.")
def dog_export(dog_spec, out_dir):
    """Write DIR/<name>.obj (neutral mesh), .bvh (neutral skeleton) and .npz (faces, weights, parents...).
    The dog: a preset, a params JSON or the shape.json of a prediction."""
    from .body.params import dog_from_spec
    from .io.export import export_dog
    for path in export_dog(dog_from_spec(dog_spec)[0], Path(out_dir)):
        click.echo(f"wrote {path}")


@dog.command("gallery")
@click.option("--out", **_OUT_FILE, help="PNG to write.")
def dog_gallery(out):
    """Draw every breed preset, shaded, side by side."""
    from .body.dog import make_dog
    from .body.params import PRESET_NAMES, preset
    from .viz.gallery import gallery_png
    _out_file(out, ".png")
    with click.progressbar(PRESET_NAMES, label="building dogs", file=sys.stderr) as names:
        dogs = [make_dog(preset(name)) for name in names]
    _write(out, gallery_png(dogs))


@cli.group("shape-model")
def shape_model():
    """PCA shape model over dogs (mesh, bone offsets, neutral rotations)."""


@shape_model.command("build")
@click.option("--out", **_OUT_FILE, help="Model file to write (.npz).")
@click.option("--random", "n_random", type=int, default=0, show_default=True, help="Random dogs to add to the presets.")
@click.option("--seed", type=int, default=0, show_default=True, help="First seed of the random dogs.")
@click.option("--exclude", multiple=True, help="A preset to leave out (repeat), e.g. the test split's dogs.")
def shape_model_build(out, n_random, seed, exclude):
    """Build the model from every breed preset (plus random dogs)."""
    from .body.shape_model import shape_model_from_presets
    _out_file(out, ".npz")
    with _Progress() as p:
        model, n_dogs = shape_model_from_presets(exclude, n_random, seed, progress=p.bar("building dogs"))
    model.save(out)
    var = model.stddevs ** 2
    click.echo(f"wrote {out}: {n_dogs} dogs, {len(var)} components, first 4 explain "
               f"{100 * var[:4].sum() / var.sum():.1f}% of the variance")


# ------------------------------------------------------------------ motion

@cli.group()
def motion():
    """Dog motion: import motion capture, generate actions, view BVH files."""


@motion.command("import")
@click.argument("capture", type=click.Path(dir_okay=False))
@click.option("--dog", "dog_spec", default="captured", show_default=True,
              help="Target dog: a preset, a params JSON, or 'captured' (the captured dog's own proportions).")
@click.option("--out", **_OUT_FILE, help="BVH to write (frame 0: neutral pose).")
def motion_import(capture, dog_spec, out):
    """Retarget a 27-joint motion capture (AI4Animation format) to a dog; prints the error last."""
    from .body.params import dog_from_spec
    from .io.bvh import write_bvh
    from .motion.bind import with_neutral_first
    from .motion.mocap import load_joint_positions
    from .motion.retarget import retarget_capture
    _out_file(out, ".bvh")
    positions = load_joint_positions(capture)
    target = None if dog_spec == "captured" else dog_from_spec(dog_spec)[0]
    with _Progress() as p:
        m, report, dog = retarget_capture(positions, target, progress=p.bar("retargeting"))
    write_bvh(out, with_neutral_first(dog, m))
    click.echo(f"wrote {out}: {report.frames} frames for {dog.name}; {report.summary()}")


@motion.command("generate")
@click.argument("action")
@click.option("--dog", "dog_spec", required=True, help="A preset name or a params JSON.")
@click.option("--seconds", type=float, default=4.0, show_default=True)
@click.option("--seed", type=int, default=0, show_default=True)
@click.option("--speed", type=float, default=None, help="m/s (default: the action's usual speed for the dog's size).")
@click.option("--turn", type=float, default=0.0, show_default=True, help="Turning rate, degrees per second.")
@click.option("--out", **_OUT_FILE, help="BVH to write (frame 0: neutral pose).")
def motion_generate(action, dog_spec, seconds, seed, speed, turn, out):
    """Generate an action, one of motion.generate.ACTIONS (listed in docs/motion.md; an unknown name prints
    them)."""
    from .body.params import dog_from_spec
    from .io.bvh import write_bvh
    from .motion.bind import with_neutral_first
    from .motion.generate import ActionSpec, generate
    _out_file(out, ".bvh")
    spec = ActionSpec(action, seconds, speed, turn, seed).validate()
    dog, _ = dog_from_spec(dog_spec)
    m, _ = generate(dog, spec)
    write_bvh(out, with_neutral_first(dog, m))
    click.echo(f"wrote {out}: {action}, {m.num_frames} frames at {1 / m.frame_time:.0f} fps for {dog.name}")


@motion.command("view")
@click.argument("bvh", type=click.Path(dir_okay=False))
@click.option("--dog", "dog_spec", default=None, help="Preset or params JSON for the flesh (default: average dog).")
@click.option("--out", **_OUT_FILE, help="GIF to write.")
@click.option("--max-frames", type=int, default=60, show_default=True)
def motion_view(bvh, dog_spec, out, max_frames):
    """Draw a BVH motion as a GIF: skinned mesh and skeleton. The skeleton is the file's own (its rest pose:
    frame 0 when that is neutral, else the OFFSETs in the dog's stance, as in a predicted skeleton.bvh);
    --dog only shapes the flesh."""
    from .body.params import DogParams, load_params
    from .io.bvh import read_bvh
    from .motion.bind import dog_for_motion
    from .viz.anim import motion_gif
    _out_file(out, ".gif")
    dog, shown = dog_for_motion(read_bvh(bvh), load_params(dog_spec) if dog_spec else DogParams("dog"), rest="auto")
    _write(out, motion_gif(dog, shown, max_frames=max_frames, title=Path(bvh).stem))


# ------------------------------------------------------------------ synthetic data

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
@click.option("--out", "out_dir", **_OUT_DIR)
def render(dog_spec, motion_path, camera, cam_pose, noise, seed, frames, out_dir):
    """Render depth and dog masks of a motion from a fixed camera, with the ground truth joints."""
    from .render.sequence import render_motion_file
    with _Progress() as p:
        n, n_in = render_motion_file(dog_spec, motion_path, Path(out_dir), camera, cam_pose, frames, noise, seed,
                                     progress=p.bar("rendering"))
    if n_in == 0:
        click.echo("warning: the dog is never fully in view; move the camera (--cam-pose) further away", err=True)
    click.echo(f"wrote {n} frames to {out_dir} ({n_in} with every joint in view)")


@cli.group()
def dataset():
    """Synthetic training data: generate (resumable, sharded) and show."""


@dataset.command("generate")
@click.option("--config", "config_path", type=click.Path(dir_okay=False), required=True, help="Dataset config JSON.")
@click.option("--out", "out_dir", **_OUT_DIR)
@click.option("--workers", type=int, default=1, show_default=True, help="Local worker processes.")
@click.option("--shard", "shard_spec", default=None, help="i/N: build only this share of the shards (cluster arrays).")
@click.option("--overwrite", is_flag=True, help="--out holds a dataset of another config: rebuild its shards with "
              "this one (finished shards of this config are kept).")
@click.option("--scheduler", default=None, help="A Dask scheduler address (tcp://HOST:8786): build the shards on its "
              "workers instead of --workers (needs rgbddog[cluster]; docs/rendering.md).")
def dataset_generate(config_path, out_dir, workers, shard_spec, overwrite, scheduler):
    """Render dogs x motions (x mirrors) x cameras into HDF5 shards; rerun to resume after a kill.
    A rerun with a changed config into the same --out is refused unless --overwrite."""
    from .data.dataset import DatasetConfig, generate_dataset, select_shards
    cfg = DatasetConfig.from_file(config_path)
    shards = select_shards(len(cfg.units()), shard_spec)
    if workers < 1:
        raise InputError("--workers must be 1 or more")
    if scheduler and shard_spec:
        raise InputError("--scheduler builds every shard: leave out --shard (that is for array jobs without Dask)")
    with _Progress() as p:
        if scheduler:
            from .data.launch_dask import connect, run_on_dask
            with connect(scheduler) as client:
                counts = run_on_dask(cfg, Path(out_dir), client, progress=p.bar("shards"), overwrite=overwrite)
        else:
            counts = generate_dataset(cfg, Path(out_dir), shards, workers, progress=p.bar("shards"),
                                      overwrite=overwrite)
    click.echo(f"{out_dir}: {counts['built']} shards built, {counts['skipped_finished']} already finished "
               f"(of {counts['shards']} for this run)")


@dataset.command("show")
@click.argument("data_dir", type=click.Path(file_okay=False))
@click.option("--index", type=int, default=0, show_default=True)
@click.option("--out", **_OUT_FILE, help="PNG to write.")
def dataset_show(data_dir, index, out):
    """Draw one sample: the network's input crop with its joints and one heatmap."""
    from .data.dataset import load_sample
    from .viz.dataset_plot import sample_png
    if index < 0:
        raise InputError("--index must be 0 or more")
    _write(out, sample_png(load_sample(Path(data_dir), index)))


# ------------------------------------------------------------------ network and pipeline

def _train_command_options():
    from .net.config import TrainConfig
    return _config_options(TrainConfig)


@cli.command("train", params=_train_command_options())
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


@cli.command("predict", params=_config_options(PredictConfig))
@click.argument("input_path", type=click.Path())
@click.option("--out", "out_dir", **_OUT_DIR)
@click.option("--intrinsics", default=None, help="Camera file (rgbddog or Open3D JSON, ROS or OpenCV YAML/XML, Azure "
              "calibration.json) or sensor name (default: the recording's own, e.g. INPUT/intrinsics.json).")
@click.option("--depth-scale", type=float, default=None, help="Metres per depth unit in the files (default: the "
              "format's; 0.001 = millimetres, 0.0001 for a RealSense D405).")
@click.option("--camera", default=None, help="Read only the files whose name starts with this prefix (several cameras "
              "in one folder), or the .bag depth topic containing it.")
@click.option("--model", "model_path", type=click.Path(dir_okay=False), default=None,
              help="Weights (.safetensors or a training ckpt.pt); default: the shipped CPU model.")
@click.option("--prior", "prior_path", type=click.Path(dir_okay=False), default=None, help="Pose prior npz (default: shipped).")
@click.option("--meshes/--no-meshes", default=True, show_default=True, help="With --refine: write meshes/NNNNNN.obj.")
@click.option("--overlays/--no-overlays", default=None, help="Write overlays/NNNNNN.png and contact_sheet.png "
              "(default: yes, except with --profile fast: drawing them costs ~50 ms a frame).")
@click.option("--video", default=None, help="Also write the overlays as a video: a .mp4 (needs rgbddog[video]) or .gif "
              "file name, relative to --out; frames at --fps.")
@click.option("--overwrite", is_flag=True, help="Replace an earlier rgbddog output in --out (whole: none of its files stay).")
@_rgb_options
def predict_cmd(input_path, out_dir, intrinsics, depth_scale, camera, model_path, prior_path, meshes, overlays, video,
                overwrite, rgb_model, rgb_class, color_camera, **options):
    """Depth frames -> 3D joints (camera frame, metres) as joints3d.csv, 2D joints as joints2d.csv, overlays;
    with --refine also the fitted skeleton.bvh and the animated dog animation.glb (in the floor frame,
    frame.json), meshes/ and shape.json.

    INPUT is a folder as 'rgbddog render' writes (depth/, optional mask/, intrinsics.json), a folder of
    16-bit PNG/TIFF/NPY depth files, one such file with --intrinsics, an Azure Kinect .mkv or a RealSense
    .bag (docs/recordings.md). Without masks the dog is found from the depth (floor removal).
    The output folder appears whole when the run ends, with rgbddog.json (what ran), or not at all.
    The options below --intrinsics are rgbddog.PredictConfig's fields; --profile sets several of them
    at once (the defaults shown are the best profile's)."""
    from .files import output_folder
    from .pipeline import predict
    from .pipeline.run import OUTPUT_NAMES
    from .viz.overlay import check_video_path
    ctx = click.get_current_context()                # options given on the command line win over --profile's
    options = {k: v for k, v in options.items() if ctx.get_parameter_source(k) is not ParameterSource.DEFAULT}
    cfg = PredictConfig.for_profile(**options)        # bad options fail before any frame is read
    if overlays is None:
        overlays = cfg.profile != "fast"
    if video:
        check_video_path(video)
    folder = output_folder(out_dir, overwrite, {"input": str(input_path)}, OUTPUT_NAMES)   # --out checked now
    with folder as tmp, _Progress() as p:
        pred = predict(input_path, intrinsics, depth_scale=depth_scale, camera=camera, model=model_path,
                       prior=prior_path, progress=p.update, rgb_model=rgb_model, rgb_class=rgb_class,
                       color_camera=color_camera, **options)
        p.close()
        folder.info |= pred.provenance()
        written = [w for w in pred.write(tmp, meshes=meshes, overlays=overlays, video=video) if w != "skipped.csv"]
    flagged = [(fr, r) for fr, f, r in zip(pred.frames, pred.flagged, pred.flag_reasons) if f]
    _echo_some([f"frame {fr}: flagged: {r}" for fr, r in flagged], "flagged.csv")
    _echo_some([f"skipped frame {fr}: {r}" for fr, r in pred.skipped], "skipped.csv")
    for note in pred.notes:
        click.echo(f"note: {note}", err=True)
    click.echo(f"wrote {out_dir}/{', '.join(written)} for {len(pred.frames)} frames"
               f"{f' ({len(pred.skipped)} skipped, see skipped.csv)' if pred.skipped else ''}"
               f"{f' ({int(pred.flagged.sum())} flagged)' if pred.flagged.any() else ''}")


@cli.command("segment")
@click.argument("input_path", type=click.Path())
@click.option("--out", "out_dir", **_OUT_DIR)
@click.option("--intrinsics", default=None, help="Camera file or sensor name (default: the recording's own).")
@click.option("--method", type=click.Choice(["auto", "continuity", "background", "floor"]), default="auto",
              show_default=True, help="auto: background model + continuity when a background can be built, else "
              "continuity; continuity: large planes removed, depth-continuous pieces scored by dog-likeness; "
              "background: nearer than the scene's background depth; floor: the older floor-plane rule.")
@click.option("--background", "background_dir", type=click.Path(), default=None,
              help="A recording of the empty scene (same camera): its median depth is the background.")
@click.option("--overwrite", is_flag=True, help="Replace an earlier rgbddog output in --out.")
@_rgb_options
def segment_cmd(input_path, out_dir, intrinsics, method, background_dir, overwrite, rgb_model, rgb_class, color_camera):
    """Find the dog in each depth frame: DIR/mask/NNNNNN.png (255 = dog), DIR/summary.json (method, frames,
    found, skipped, per-frame area) and DIR/skipped.csv (frame, reason). See docs/segmentation.md."""
    import csv
    import io
    import json
    import numpy as np
    from .files import atomic_write, atomic_write_text, output_folder
    from .io.recording import depth_metres, mask_png, open_recording
    from .segment import segment_frames
    if background_dir is not None and method not in ("auto", "background"):
        raise InputError(f"--background is used by --method auto or background, not {method}")
    if rgb_model is not None and (method != "auto" or background_dir is not None):
        raise InputError("--rgb-model replaces the depth methods: leave out --method and --background")
    rgb = None
    if rgb_model is not None:
        from .segment.rgb import OnnxSegmenter, RgbSegmenter
        onnx = OnnxSegmenter(rgb_model, rgb_class)
        src = open_recording(input_path, intrinsics, color=True, color_camera=color_camera)
        rgb = RgbSegmenter(onnx, src.cam, src.color_camera)
    else:
        src = open_recording(input_path, intrinsics)
    background = None
    if background_dir is not None:
        bg_src = open_recording(background_dir, intrinsics)
        if (bg_src.cam.width, bg_src.cam.height) != (src.cam.width, src.cam.height):
            raise InputError(f"--background frames are {bg_src.cam.width}x{bg_src.cam.height} but INPUT's are "
                             f"{src.cam.width}x{src.cam.height}")
        from .segment.segmenter import spread_sample
        background = np.array(spread_sample((depth_metres(f.depth_mm) for f in bg_src), length=bg_src.length))
        if len(background) == 0:
            raise InputError(f"--background '{background_dir}': no readable depth frames")
    folder = output_folder(out_dir, overwrite, {"input": str(input_path), "method": "rgb" if rgb else method},
                           ("mask", "summary.json", "skipped.csv"))
    with folder as tmp, _Progress() as p:
        if rgb is None:
            seg, results = segment_frames(src, src.cam, method, background, progress=p.bar("segmenting"))
            resolved = seg.resolved
        else:
            resolved, bar = f"rgb ({Path(rgb_model).name})", p.bar("segmenting (RGB model)")

            def rgb_results():                        # (frame, mask, reason) as segment_frames yields them
                for k, f in enumerate(src):
                    yield (f.frame, *rgb.mask(f))
                    bar(k + 1, src.length or k + 1)
            results = rgb_results()
        area, skipped, n = {}, [], 0
        for frame, m, reason in results:
            n += 1
            atomic_write(tmp / "mask" / f"{frame:06d}.png", lambda fh, m=m: fh.write(mask_png(m)))
            area[str(frame)] = int(m.sum())
            if reason:
                skipped.append((frame, reason))
        skipped += [(fr, r) for fr, r in src.skipped]
        p.close()
        buf = io.StringIO()
        w = csv.writer(buf, lineterminator="\n")
        w.writerow(["frame", "reason"])
        w.writerows(sorted(skipped))
        atomic_write_text(tmp / "skipped.csv", buf.getvalue())
        summary = {"method": "rgb" if rgb else method, "resolved": resolved, "background": background_dir, "frames": n,
                   "found": n - sum(1 for fr, _ in skipped if str(fr) in area), "skipped": len(skipped),
                   "area_px": area}
        atomic_write_text(tmp / "summary.json", json.dumps(summary, indent=1) + "\n")
        folder.info["resolved"] = resolved
    _echo_some([f"no dog in frame {fr}: {r}" for fr, r in sorted(skipped)], "skipped.csv")
    click.echo(f"wrote {out_dir}/mask/ for {n} frames ({summary['found']} with the dog; method {resolved})")


@cli.command("live")
@click.argument("recording", required=False, type=click.Path())
@click.option("--sensor", type=click.Choice(["azure", "realsense", "replay"]), required=True,
              help="azure (pyk4a) or realsense (pyrealsense2): a live camera, pip install 'rgbddog[live]'; replay: "
              "RECORDING (a folder of depth PNGs, .mkv, .bag) fed at its frame rate in real time.")
@click.option("--out", "out_dir", type=click.Path(file_okay=False), default=None,
              help="Folder for joints3d.csv, joints2d.csv, timing.csv, skipped.csv, flagged.csv (rows appended as "
              "frames come; the folder appears when the session ends, Ctrl-C included).")
@click.option("--overwrite", is_flag=True, help="Replace an earlier rgbddog output in --out.")
@click.option("--intrinsics", default=None, help="Camera file or sensor name, replacing the recording's or the "
              "device's own (same image size).")
@click.option("--depth-scale", type=float, default=None, help="Metres per depth unit: replay (the files') or "
              "realsense (instead of the device's); the Azure Kinect is always millimetres.")
@click.option("--fps", type=float, default=None, help="Frames per second: replay rate (default the recording's, "
              "else 30) or the sensor's (default 30).")
@click.option("--as-fast-as-possible", "fast", is_flag=True, help="replay: no real-time pacing; every frame is "
              "processed, none dropped (offline use).")
@click.option("--masks/--no-masks", default=True, show_default=True, help="replay: use the recording's mask/ "
              "files where present (else the dog is segmented every frame).")
@click.option("--segment", type=click.Choice(["continuity", "floor", "auto", "background"]), default="continuity",
              show_default=True, help="Finding the dog in frames without a mask (docs/live.md): continuity tracks "
              "it frame to frame; auto/background build a background model from the first 60 frames.")
@click.option("--refine", type=click.Choice(["fast", "none"]), default="fast", show_default=True,
              help="fast: the causal fast refinement (refine.fast.FastRefiner: running bone lengths, the dog's "
              "linear pose basis once 30 frames are in, smoothing at the frame rate); none: the network alone.")
@click.option("--model", "model_path", type=click.Path(dir_okay=False), default=None,
              help="Weights (.safetensors or a training ckpt.pt); default: the shipped CPU model.")
@click.option("--device", default="auto", show_default=True, help="Where the network runs: auto (a CUDA GPU when torch "
              "sees one, else the CPU), cpu, cuda, cuda:1, mps.")
@click.option("--threads", type=int, default=1, show_default=True, help="torch threads for the network (one frame at "
              "a time: 1 measured fastest, docs/live.md); 0 keeps torch's default.")
@click.option("--seconds", type=float, default=None, help="Stop after this many seconds.")
@click.option("--frames", "max_frames", type=int, default=None, help="Stop after this many processed frames.")
@click.option("--depth-mode", default="NFOV_UNBINNED", show_default=True, help="azure: NFOV_UNBINNED, NFOV_2X2BINNED, "
              "WFOV_2X2BINNED or WFOV_UNBINNED.")
@click.option("--resolution", default="848x480", show_default=True, help="realsense: the depth stream's WxH.")
@click.option("--serial", default=None, help="realsense: the camera's serial number (default: the first).")
def live_cmd(recording, sensor, out_dir, overwrite, intrinsics, depth_scale, fps, fast, masks, segment, refine, model_path,
             device, threads, seconds, max_frames, depth_mode, resolution, serial):
    """Joints per frame from a live depth camera or a replayed recording, with a one-line status on stderr
    (frames/s, latency arrival -> joints, dropped frames). When busy, the pipeline drops the older frame
    (newest wins): latency and memory stay bounded. Stops at the end of a replay, after --seconds or
    --frames, or on Ctrl-C (cleanly: what was done is written). See docs/live.md."""
    import contextlib
    import signal
    import time
    from .camera import load_camera
    from .files import output_folder
    from .io import live_sensors
    from .io.sensors import check_depth_scale
    from .pipeline.live import LIVE_OUTPUT_NAMES, LiveRecorder, latency_summary, live
    if (recording is None) != (sensor != "replay"):
        raise InputError("--sensor replay needs a RECORDING; azure and realsense take none" if recording is None
                         else f"RECORDING is for --sensor replay, not {sensor}")
    if fps is not None and not fps > 0 or seconds is not None and not seconds > 0 or \
            max_frames is not None and max_frames < 1:
        raise InputError("--fps and --seconds must be > 0 and --frames >= 1")
    if threads < 0:
        raise InputError("--threads must be 1 or more (0: torch's default)")
    if (fast or not masks) and sensor != "replay":
        raise InputError("--as-fast-as-possible and --no-masks are for --sensor replay")
    folder = None if out_dir is None else output_folder(out_dir, overwrite, {"sensor": sensor, "input": recording},
                                                        LIVE_OUTPUT_NAMES)          # --out checked before the sensor
    stop = []
    if sensor == "replay":
        source = live_sensors.replay(recording, fps, not fast, intrinsics, depth_scale, masks=masks)
    elif sensor == "azure":
        if depth_scale is not None and abs(depth_scale - 0.001) > 1e-12:
            raise InputError("--depth-scale: the Azure Kinect's depth is always millimetres (0.001)")
        source = live_sensors.azure_frames(depth_mode, int(fps or 30), stop=lambda: bool(stop))
    else:
        try:
            w, h = (int(v) for v in resolution.lower().split("x"))
        except ValueError:
            raise InputError(f"--resolution {resolution!r} must be WxH, e.g. 848x480") from None
        source = live_sensors.realsense_frames(w, h, int(fps or 30), serial, check_depth_scale(depth_scale),
                                               stop=lambda: bool(stop))
    cam = source.cam
    if intrinsics is not None and sensor != "replay":
        cam = load_camera(intrinsics)
        if (cam.width, cam.height) != (source.cam.width, source.cam.height):
            source.close()
            raise InputError(f"--intrinsics is {cam.width}x{cam.height} but the sensor gives "
                             f"{source.cam.width}x{source.cam.height} frames")

    def on_signal(signum, _frame):                      # first Ctrl-C (or SIGTERM): finish the frame, stop
        if stop:
            raise KeyboardInterrupt                      # a second one: stop now
        stop.append(signum)
    try:
        from .refine.fast import FastRefiner
        refiner = FastRefiner(fps=source.fps) if refine == "fast" else None
        stream = live(source, cam, model=model_path, segment=segment, refiner=refiner, device=device,   # loads the network
                      threads=threads or None)
    except BaseException:
        source.close()
        raise
    try:
        old = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    except ValueError:                                  # not the main thread: Ctrl-C ends as KeyboardInterrupt
        old = {}
    recent, count, shown, started = [], 0, 0.0, time.perf_counter()
    try:
        with (folder if folder is not None else contextlib.nullcontext()) as tmp, \
                (LiveRecorder(tmp) if tmp is not None else contextlib.nullcontext()) as rec:
            try:
                for j in stream:
                    count += 1
                    recent = recent[-299:] + [j]           # the status and the summary: the last 300 frames
                    if rec is not None:
                        rec.add(j)
                    now = time.perf_counter()
                    if now - shown > 0.5:
                        shown = now
                        s = latency_summary(recent[-60:], stream.dropped)
                        click.echo(f"\rframe {j.frame}: {s['processed_fps']:.1f} frames/s, latency "
                                   f"{1000 * s['latency_p50_s']:.0f} ms (p95 {1000 * s['latency_p95_s']:.0f}), "
                                   f"dropped {stream.dropped}, {'dog' if j.ok else 'no dog'}   ", nl=False, err=True)
                    if stop or (seconds is not None and now - started >= seconds) or \
                            (max_frames is not None and count >= max_frames):
                        break
            except KeyboardInterrupt:                    # a second Ctrl-C: stop now, still keep what was done
                stop.append(signal.SIGINT)
            finally:
                stream.close()
                click.echo("", err=True)
            if folder is not None:
                folder.info |= {"written_by": "rgbddog live", "fps": source.fps, "segment": segment, "refine": refine,
                                "realtime": source.realtime, "frames": count, "dropped": stream.dropped,
                                "stopped_by": "signal" if stop else "end"}
    finally:
        for sig, handler in old.items():
            signal.signal(sig, handler)
    s = latency_summary(recent, stream.dropped)
    ms = {k: 1000 * s.get(f"latency_{k}_s", float("nan")) for k in ("p50", "p95", "max")}
    click.echo(f"{f'wrote {out_dir}/ for' if out_dir else 'processed'} {count} frames, {stream.dropped} dropped; "
               f"latency arrival -> joints (last {len(recent)} frames) p50 {ms['p50']:.0f} ms, p95 {ms['p95']:.0f} ms, "
               f"max {ms['max']:.0f} ms{' (stopped by a signal)' if stop else ''}")


def _echo_some(lines: list[str], where: str, most: int = 5) -> None:
    """The first `most` lines on stderr, then how many more there are in `where`."""
    for line in lines[:most]:
        click.echo(line, err=True)
    if len(lines) > most:
        click.echo(f"... and {len(lines) - most} more in {where}", err=True)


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


@cli.command("export")
@click.argument("pred_dir", metavar="PRED", type=click.Path(file_okay=False))
@click.option("--format", "fmt", type=click.Choice(TRACK_FORMATS), required=True,
              help="anipose: 3D CSV (as 'anipose triangulate' writes); dlc: DeepLabCut 2D .csv or .h5; "
                   "sleap: SLEAP analysis .h5 or .slp (2D); nwb: NWB with ndx-pose (3D, metres).")
@click.option("--out", **_OUT_FILE, help="File to write: .csv (anipose, dlc), .h5 (dlc, sleap), .slp (sleap) or "
                                         ".nwb (nwb); .h5, .slp and .nwb need rgbddog[export].")
@click.option("--units", type=click.Choice(list(TRACK_UNITS)), default="mm", show_default=True,
              help="anipose: unit of x, y, z, error and center.")
@click.option("--frame", type=click.Choice(["camera", "floor"]), default=None,
              help="anipose, nwb: the 3D frame; default floor when PRED's frame.json has one, else camera.")
@click.option("--recording", type=click.Path(), default=None,
              help="The recording PRED was predicted from: SLEAP's video (its depth PNGs) and NWB's frame rate.")
@click.option("--fps", type=float, default=None,
              help="nwb: frame rate when PRED has no skeleton.bvh (default: the recording's, else 30).")
def export_cmd(pred_dir, fmt, out, units, frame, recording, fps):
    """A folder written by predict -> another tool's track file: Anipose 3D CSV or NWB (floor or camera frame,
    joints3d.csv), DeepLabCut or SLEAP 2D (pixels, joints2d.csv). See docs/exports.md."""
    from .io.tracks import export_tracks
    click.echo(f"wrote {export_tracks(pred_dir, fmt, out, units, frame, recording, fps)}")


@cli.command("gait")
@click.argument("pred_dir", metavar="PRED", type=click.Path(file_okay=False))
@click.option("--out", "out_dir", **_OUT_DIR, help="Folder to write gait.json, footfalls.csv/png, angles.csv/png.")
@click.option("--fps", type=float, default=None, help="Frame rate when PRED has no skeleton.bvh (default 30).")
def gait_cmd(pred_dir, out_dir, fps):
    """Footfalls, stride length, cadence, duty factor, speed, the gait's name and leg joint angles from a
    folder written by predict (joints3d.csv; the floor is fitted from the paws). See docs/gait.md."""
    from .gait import gait_report
    if fps is not None and not fps > 0:
        raise InputError(f"--fps {fps} must be > 0")
    g, written = gait_report(pred_dir, out_dir, fps=fps)
    click.echo(f"{g.name}: stride {g.stride_length:.3f} m, {g.cadence:.1f} strides/min, duty factor "
               f"{g.duty_factor:.2f}, {g.speed_mps:.2f} m/s")
    click.echo(f"wrote {out_dir}/{', '.join(written)}")


@cli.command("view")
@click.argument("pred_dir", metavar="PRED", type=click.Path(file_okay=False))
@click.option("--recording", "recording", type=click.Path(), default=None,
              help="The recording PRED was predicted from: adds its depth point cloud (dog + sparse background).")
@click.option("--out", **_OUT_FILE, help="HTML file to write (one self-contained file, opens from disk).")
def view_cmd(pred_dir, recording, out):
    """A 3D viewer of a folder written by predict: one HTML file (three.js inlined, no network) with the
    skeleton coloured by score, the fitted dog's skinned mesh (from animation.glb; a prediction with a
    refinement), the depth point cloud, play/pause, a frame slider, orbit controls and checkboxes to show
    or hide mesh, cloud and skeleton."""
    from .viz.viewer import write_viewer
    path = write_viewer(pred_dir, _out_file(out, ".html"), recording=recording)
    mesh = "" if (Path(pred_dir) / "animation.glb").is_file() else "; no mesh: PRED has no animation.glb (--refine none)"
    click.echo(f"wrote {path} ({path.stat().st_size / 1e6:.1f} MB{mesh})")


# ------------------------------------------------------------------ prior

@cli.group()
def prior():
    """Pose prior: the paper's hierarchical GPLVM over joint rotations."""


@prior.command("train")
@click.option("--motions", "motion_paths", multiple=True, type=click.Path(dir_okay=False), required=True,
              help="BVH files (repeat the option), e.g. from 'motion import' and 'motion generate'.")
@click.option("--out", **_OUT_FILE, help=".npz to write.")
@click.option("--max-poses", type=int, default=400, show_default=True, help="Subsample to this many poses.")
@click.option("--iters", type=int, default=300, show_default=True)
@click.option("--no-mirror", is_flag=True, help="Do not add the mirror image of every pose.")
@click.option("--seed", type=int, default=0, show_default=True)
def prior_train(motion_paths, out, max_poses, iters, no_mirror, seed):
    """Fit the H-GPLVM pose prior to motions (mirrored, near-duplicates removed) and save it as npz."""
    import time
    from .io.bvh import read_bvh
    from .prior.pose_prior import build_prior, pose_rows_from_motions, read_back_error_mm, save_prior
    _out_file(out, ".npz")
    if max_poses < 10 or iters < 1:
        raise InputError("--max-poses must be >= 10 and --iters >= 1")
    motions = [read_bvh(p) for p in motion_paths]
    quats, trans = pose_rows_from_motions(motions, mirror=not no_mirror)
    t0 = time.time()
    with _Progress() as p:
        bar = p.bar("fitting H-GPLVM")
        model = build_prior(quats, trans, max_poses, iters, seed, progress=lambda k, n, loss: bar(k, n))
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
@click.option("--out", **_OUT_FILE, help="PNG to write.")
def prior_samples(prior_path, dog_spec, count, seed, out):
    """Draw poses sampled from the prior's root latent space, decoded down the tree, as a PNG."""
    from .body.params import dog_from_spec
    from .prior.pose_prior import load_prior
    from .shipped import prior_path as shipped_prior
    from .viz.prior_plot import prior_samples_png
    if not out.endswith(".png") or not 1 <= count <= 64:
        raise InputError("--out must end in .png and -n be 1..64")
    png = prior_samples_png(load_prior(prior_path or shipped_prior()), dog_from_spec(dog_spec)[0], count, seed=seed)
    _write(out, png, f": {count} poses from the prior's root latent space")


def main(argv=None):
    """Entry point: click, with our input errors (InputError, OSError) as one line and exit code 2; any other
    exception is a bug: one line asking for a report, exit code 1 (RGBDDOG_DEBUG=1 shows the traceback);
    Ctrl-C: "aborted", exit code 130."""
    def one_line(e) -> str:
        return " ".join(str(e).split())

    try:
        try:
            cli.main(args=argv, prog_name="rgbddog", standalone_mode=False)
        except click.exceptions.Abort as e:
            if isinstance(e.__cause__, EOFError):    # click turns EOFError into Abort; we never prompt,
                raise e.__cause__ from None          # so it came from reading a file: not a Ctrl-C
            raise
    except (click.exceptions.Abort, KeyboardInterrupt):
        click.echo("aborted", err=True)
        sys.exit(130)
    except click.ClickException as e:       # bad options: click's own message
        e.show()
        sys.exit(2 if isinstance(e, click.UsageError) else e.exit_code)
    except InputError as e:
        click.echo(f"error: {one_line(e)}", err=True)
        sys.exit(2)
    except OSError as e:                      # cannot read or write a path the user gave
        where = f" ({e.filename})" if e.filename else ""
        click.echo(f"error: {one_line(e.strerror or e)}{where}; check the path and its permissions", err=True)
        sys.exit(2)
    except Exception as e:                    # noqa: BLE001 - a bug: one line, the traceback on request
        if os.environ.get("RGBDDOG_DEBUG", "") not in ("", "0"):
            raise
        click.echo(f"error: internal error ({type(e).__name__}: {one_line(e)}); please report it with the command; "
                   "RGBDDOG_DEBUG=1 shows the traceback", err=True)
        sys.exit(1)


if __name__ == "__main__":
    main()
