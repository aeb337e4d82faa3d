"""Predicted joints as other pose tools' track files: Anipose 3D CSV, DeepLabCut 2D CSV / H5, SLEAP 2D
(analysis HDF5 or .slp) and NWB 3D (ndx-pose).

Input is a folder written by `rgbddog predict` (joints3d.csv, joints2d.csv; io.joints_csv; frame.json when
predict refined). Joint names are the dataset's 43 (body.skeleton.JOINT_NAMES), in that order; the skeleton's
edges are its bones (parent, child) from body.skeleton.PARENTS.

3D frames (`frame`, for anipose and nwb): 'camera' is our camera frame (x right, y down, z forward, origin
at the optical centre); 'floor' is predict's floor frame (frame.json: y up, floor at y = 0, origin on the
floor below the dog's mean root; segment.ground), p_floor = R p_cam + t with frame.json's cam_to_world
T = [[R, t], [0, 1]]. Default: 'floor' when frame.json has one (its "frame" is "floor"), else 'camera'.

- Anipose 3D CSV (what `anipose triangulate` writes): per joint <j>_x, _y, _z, _error, _ncams, _score,
  then M_00..M_22, center_0..center_2, fnum. x, y, z are in `frame`, in mm (default) or m. M and center are
  Anipose's axis alignment: the CSV point p_csv and the calibration (here: camera) point p_cam are related
  by p_csv = M p_cam - center, i.e. p_cam = M^T (p_csv + center) (anipose/triangulate.py
  correct_coordinate_frame writes `points.dot(M.T) - center`; anipose/project_2d.py reads back
  `(points + center).dot(inv(M.T))`). Floor frame: M = R, center = -t (in the CSV's unit); camera frame:
  identity and zeros. We have no reprojection error: _error is the refinement's per-frame fit_loss
  (joints3d.csv, metres) in the same length unit, 0 without a refinement; NaN on flagged frames and for
  non-finite joints (Anipose's filters drop points whose error is NaN). _ncams = 1; _score = our joint
  score. fnum = the recording's frame number.
- DeepLabCut 2D (what `analyze_videos` writes): columns (scorer, bodyparts, coords) with coords
  x, y, likelihood (full-image pixels, our score); the index is the frame number, one row per frame from 0
  to the last one (frames predict did not write are NaN rows, so row k is video frame k). `.csv` has three
  header rows and the index as first column; `.h5` is that DataFrame under key "df_with_missing"
  (pandas + PyTables: pip install 'rgbddog[export]').
- SLEAP (sleap-io): Labels with one skeleton, one track "dog" and per predicted frame one PredictedInstance
  (points (43, 2) full-image pixels from joints2d.csv, point scores = our scores, instance score = their
  mean); frame_idx = the recording's frame number. `.h5` is SLEAP's analysis HDF5 (sleap_io.save_analysis_h5,
  frames 0..last), `.slp` a SLEAP labels file. Video: the recording's depth folder (SLEAP reads it as an
  image sequence) when `recording` is given and its frames are numbered 0..N-1 (so SLEAP's image k is
  frame k), else the placeholder filename PLACEHOLDER_VIDEO.
- NWB (pynwb + ndx-pose): processing module "behavior" with a Skeletons container (Skeleton "dog": nodes,
  edges) and a PoseEstimation "PoseEstimation" holding one PoseEstimationSeries per joint: data (F, 3) in
  metres in `frame` (reference_frame says which), confidence = score, timestamps = frame number / fps s.
"""
from __future__ import annotations

import datetime
import json
import tempfile
import uuid
from pathlib import Path

import numpy as np

from ..body.skeleton import JOINT_NAMES, PARENTS
from ..errors import InputError
from ..files import atomic_write, atomic_write_text
from .joints_csv import read_joints2d, read_table

FORMATS = ("anipose", "dlc", "sleap", "nwb")
UNITS = {"mm": 1000.0, "m": 1.0}
FRAMES = ("camera", "floor")
#: per format: the PRED file it reads and the --out suffixes it writes
SOURCES = {"anipose": ("joints3d.csv", (".csv",)), "dlc": ("joints2d.csv", (".csv", ".h5")),
           "sleap": ("joints2d.csv", (".h5", ".slp")), "nwb": ("joints3d.csv", (".nwb",))}
PLACEHOLDER_VIDEO = "depth_frames_unknown.mp4"
DEFAULT_FPS = 30.0          # as pipeline.config.DEFAULT_FPS
_EXTRA_HELP = "pip install 'rgbddog[export]'"
_REFERENCE = {
    "camera": "rgbddog camera frame of the depth camera: origin at its optical centre, x right, y down, "
              "z forward along the optical axis; metres",
    "floor": "rgbddog floor frame (frame.json of the prediction): y up along the floor normal, the floor at "
             "y = 0, origin on the floor below the dog's mean root, -z the camera's viewing direction "
             "projected on the floor; metres; p_floor = cam_to_world @ [p_camera, 1]"}


def edges() -> list[tuple[int, int]]:
    """The skeleton's 42 bones as (parent, child) joint indices."""
    return [(int(p), j) for j, p in enumerate(PARENTS) if p >= 0]


def _fmt(v: float) -> str:
    """A CSV number; NaN as an empty field (as pandas writes it and reads it back)."""
    return f"{v:.10g}" if np.isfinite(v) else ""


def to_frame(joints_m, cam_to_frame=None) -> np.ndarray:
    """Camera-frame points (..., 3) metres -> the frame of the (4, 4) rigid map cam_to_frame (None: unchanged)."""
    p = np.asarray(joints_m, float)
    if cam_to_frame is None:
        return p
    T = np.asarray(cam_to_frame, float)
    return p @ T[:3, :3].T + T[:3, 3]


def anipose_csv_text(frames, joints_m, score, fit_loss=None, flagged=None, units: str = "mm",
                     cam_to_frame=None) -> str:
    """Anipose 3D CSV text. frames (F,) int, joints_m (F, 43, 3) camera frame metres, score (F, 43),
    fit_loss (F,) metres or None, flagged (F,) bool or None; units 'mm' or 'm' for x, y, z, error and center;
    cam_to_frame (4, 4) camera -> output frame [[R, t]] or None (camera frame): M = R, center = -t."""
    if units not in UNITS:
        raise InputError(f"units '{units}' unknown; use one of {', '.join(UNITS)}")
    k = UNITS[units]
    T = np.eye(4) if cam_to_frame is None else np.asarray(cam_to_frame, float)
    frames, score = np.asarray(frames), np.asarray(score, float)
    xyz = to_frame(joints_m, T) * k
    n = len(frames)
    error = np.zeros(n) if fit_loss is None else np.asarray(fit_loss, float) * k
    if flagged is not None:
        error = np.where(np.asarray(flagged) > 0, np.nan, error)
    ok = np.isfinite(xyz).all(-1)                                           # (F, 43)
    per = np.stack([xyz[..., 0], xyz[..., 1], xyz[..., 2], np.where(ok, error[:, None], np.nan),
                    np.where(ok, 1.0, np.nan), np.where(ok, score, np.nan)], -1)   # (F, 43, 6)
    head = [f"{j}_{c}" for j in JOINT_NAMES for c in ("x", "y", "z", "error", "ncams", "score")]
    head += [f"M_{i}{j}" for i in range(3) for j in range(3)] + [f"center_{i}" for i in range(3)] + ["fnum"]
    tail = ",".join(_fmt(v) for v in list(T[:3, :3].reshape(-1)) + list(-T[:3, 3] * k + 0.0))
    rows = [",".join(head)] + [",".join(_fmt(v) for v in p.reshape(-1)) + f",{tail},{int(f)}"
                               for f, p in zip(frames, per)]
    return "\n".join(rows) + "\n"


def _check_frames(frames) -> np.ndarray:
    frames = np.asarray(frames, int)
    if (frames < 0).any() or len(np.unique(frames)) != len(frames):
        raise InputError("joints2d.csv has negative or repeated frame numbers; rerun 'rgbddog predict'")
    return frames


def dense_rows(frames, uv, score):
    """Rows 0..last frame: frames (F,) int, uv (F, 43, 2), score (F, 43) -> (index (N,), uv (N, 43, 2),
    score (N, 43)), NaN where predict wrote no frame."""
    frames = _check_frames(frames)
    n = int(frames.max()) + 1
    out_uv, out_s = np.full((n, len(JOINT_NAMES), 2), np.nan), np.full((n, len(JOINT_NAMES)), np.nan)
    out_uv[frames], out_s[frames] = uv, score
    return np.arange(n), out_uv, out_s


def dlc_csv_text(frames, uv, score, scorer: str = "rgbddog") -> str:
    """DeepLabCut 2D CSV text (three header rows, index first). frames (F,), uv (F, 43, 2) px, score (F, 43)."""
    index, uv, score = dense_rows(frames, uv, score)
    cols = [(j, c) for j in JOINT_NAMES for c in ("x", "y", "likelihood")]
    rows = ["scorer," + ",".join(scorer for _ in cols), "bodyparts," + ",".join(j for j, _ in cols),
            "coords," + ",".join(c for _, c in cols)]
    vals = np.concatenate([uv, score[..., None]], -1).reshape(len(index), -1)
    rows += [f"{i}," + ",".join(_fmt(v) for v in r) for i, r in zip(index, vals)]
    return "\n".join(rows) + "\n"


def _need(modules: tuple[str, ...], what: str) -> None:
    """Import the optional libraries a format needs, else a one-line InputError naming the extra."""
    import importlib
    for m in modules:
        try:
            importlib.import_module(m)
        except ImportError:
            extra = "pip install 'rgbddog[sleap]'" if m == "sleap_io" else _EXTRA_HELP
            raise InputError(f"{what} needs {', '.join(modules)}; {extra}") from None


def dlc_dataframe(frames, uv, score, scorer: str = "rgbddog"):
    """The DeepLabCut pandas DataFrame: columns MultiIndex (scorer, bodyparts, coords), index 0..last frame."""
    _need(("pandas",), "DeepLabCut .h5")
    import pandas as pd
    index, uv, score = dense_rows(frames, uv, score)
    cols = pd.MultiIndex.from_product([[scorer], list(JOINT_NAMES), ["x", "y", "likelihood"]],
                                      names=["scorer", "bodyparts", "coords"])
    return pd.DataFrame(np.concatenate([uv, score[..., None]], -1).reshape(len(index), -1), index=index,
                        columns=cols)


def _write_via_path(path: Path, build) -> Path:
    """For libraries that write to a file name: build(tmp) writes a temporary file (same suffix) aside, then
    it is moved to `path` whole, so nothing half-written is left there."""
    path = Path(path)
    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d) / ("tracks" + path.suffix)
        build(tmp)
        data = tmp.read_bytes()
    return atomic_write(path, lambda f: f.write(data))


def write_dlc_h5(path: Path, frames, uv, score, scorer: str = "rgbddog") -> Path:
    """DeepLabCut .h5 (key 'df_with_missing', table format), written whole or not at all."""
    df = dlc_dataframe(frames, uv, score, scorer)
    _need(("tables",), "DeepLabCut .h5")                        # pandas' HDF5 backend
    return _write_via_path(path, lambda tmp: df.to_hdf(tmp, key="df_with_missing", format="table", mode="w"))


def sleap_labels(frames, uv, score, video):
    """sleap_io.Labels: frames (F,) int frame numbers, uv (F, 43, 2) full-image pixels, score (F, 43);
    video a sleap_io.Video (`sleap_video`)."""
    import sleap_io as sio
    skeleton = sio.Skeleton(nodes=list(JOINT_NAMES), edges=edges(), name="rgbddog")
    track = sio.Track(name="dog")
    lfs = []
    for f, p, s in zip(np.asarray(frames, int), np.asarray(uv, float), np.asarray(score, float)):
        inst_score = float(np.nanmean(s)) if np.isfinite(s).any() else 0.0
        inst = sio.PredictedInstance.from_numpy(p, skeleton, point_scores=s, score=inst_score, track=track)
        lfs.append(sio.LabeledFrame(video=video, frame_idx=int(f), instances=[inst]))
    return sio.Labels(labeled_frames=lfs, videos=[video], skeletons=[skeleton], tracks=[track],
                      provenance={"software": "rgbddog"})


def sleap_video(recording, frames):
    """The sleap_io.Video (not opened): the recording's depth folder (absolute path; SLEAP reads a folder as an
    image sequence, its images in name order) when its frames are numbered 0..N-1, else PLACEHOLDER_VIDEO.
    Every predicted frame (frames (F,)) must be in the recording."""
    _need(("sleap_io",), "SLEAP export")
    import sleap_io as sio
    if recording is None:
        return sio.Video(filename=PLACEHOLDER_VIDEO, open_backend=False)
    from .recording import list_frames
    files = list_frames(recording)[1]
    numbers = [f.frame for f in files]
    missing = sorted(set(int(f) for f in frames) - set(numbers))
    if missing:
        raise InputError(f"recording '{recording}' has no frame {missing[0]}; give the recording PRED came from")
    ok = numbers == list(range(len(numbers)))
    return sio.Video(filename=str(files[0].depth.parent.resolve()) if ok else PLACEHOLDER_VIDEO, open_backend=False)


def write_sleap(path: Path, labels) -> Path:
    """`.h5`: SLEAP analysis HDF5 (frames 0..last, SLEAP's default axis order); `.slp`: SLEAP labels."""
    import sleap_io as sio
    if Path(path).suffix.lower() == ".h5":
        return _write_via_path(path, lambda tmp: sio.save_analysis_h5(labels, str(tmp)))
    return _write_via_path(path, lambda tmp: sio.save_slp(labels, str(tmp), verbose=False))


def nwb_file(frames, joints_m, score, fps: float, frame: str = "camera"):
    """pynwb.NWBFile with behavior/Skeletons and behavior/PoseEstimation: frames (F,) int, joints_m (F, 43, 3)
    metres in `frame` ('camera' or 'floor', described in each series' reference_frame), score (F, 43)."""
    _need(("pynwb", "ndx_pose"), "NWB export")
    from ndx_pose import PoseEstimation, PoseEstimationSeries, Skeleton, Skeletons
    from pynwb import NWBFile
    from ..version import __version__
    nwb = NWBFile(session_description="rgbddog predict: 3D joints of a dog from depth images",
                  identifier=str(uuid.uuid4()), session_start_time=datetime.datetime.now(datetime.timezone.utc))
    skeleton = Skeleton(name="dog", nodes=list(JOINT_NAMES), edges=np.array(edges(), dtype="uint8"))
    series, t = [], np.asarray(frames, float) / fps
    for j, name in enumerate(JOINT_NAMES):
        series.append(PoseEstimationSeries(
            name=name, data=np.asarray(joints_m, float)[:, j], unit="m", reference_frame=_REFERENCE[frame],
            timestamps=series[0] if series else t, confidence=np.asarray(score, float)[:, j],
            confidence_definition="rgbddog joint score in [0, 1]"))
    pose = PoseEstimation(name="PoseEstimation", pose_estimation_series=series, skeleton=skeleton,
                          description=f"rgbddog joints3d.csv in the {frame} frame; frame k at k / {fps:g} s",
                          scorer="rgbddog", source_software="rgbddog", source_software_version=__version__)
    behavior = nwb.create_processing_module(name="behavior", description="3D pose of the dog (rgbddog)")
    behavior.add(Skeletons(skeletons=[skeleton]))
    behavior.add(pose)
    return nwb


def write_nwb(path: Path, nwb) -> Path:
    from pynwb import NWBHDF5IO

    def build(tmp):
        with NWBHDF5IO(str(tmp), "w") as io:
            io.write(nwb)
    return _write_via_path(path, build)


def floor_map(pred_dir) -> np.ndarray | None:
    """PRED/frame.json's (4, 4) camera -> floor map when predict found a floor ("frame": "floor"), else None."""
    path = Path(pred_dir) / "frame.json"
    if not path.is_file():
        return None
    try:
        d = json.loads(path.read_text())
        T = np.asarray(d["cam_to_world"], float) if d.get("frame") == "floor" else None
    except (ValueError, KeyError, TypeError, AttributeError):
        raise InputError(f"'{path}' is not a frame.json as 'rgbddog predict' writes it") from None
    if T is not None and (T.shape != (4, 4) or not np.isfinite(T).all()):
        raise InputError(f"'{path}': cam_to_world must be a finite 4x4 matrix")
    return T


def choose_frame(pred_dir, frame: str | None) -> tuple[str, np.ndarray | None]:
    """frame 'camera', 'floor' or None (floor when PRED has one) -> (name, (4, 4) camera -> frame or None)."""
    if frame is not None and frame not in FRAMES:
        raise InputError(f"frame '{frame}' unknown; use one of {', '.join(FRAMES)}")
    T = None if frame == "camera" else floor_map(pred_dir)
    if frame == "floor" and T is None:
        raise InputError(f"'{pred_dir}' has no floor frame (frame.json with \"frame\": \"floor\"); "
                         "use --frame camera or predict with --refine and --frame floor")
    return ("floor", T) if T is not None else ("camera", None)


def _frame_time(bvh: Path) -> float | None:
    from .bvh import BvhError, parse_bvh
    if not bvh.is_file():
        return None
    try:
        ft = parse_bvh(bvh.read_text(errors="replace"))[2]
    except BvhError:
        return None
    return ft if ft and ft > 0 else None


def choose_fps(pred_dir, recording=None, fps: float | None = None) -> float:
    """Frames per second: PRED/skeleton.bvh's (what predict used), else `fps`, else the recording's
    intrinsics.json fps, else 30."""
    ft = _frame_time(Path(pred_dir) / "skeleton.bvh")
    if ft:
        return 1.0 / ft
    if fps is not None:
        if not (np.isfinite(fps) and fps > 0):
            raise InputError(f"fps {fps} must be > 0")
        return float(fps)
    from .recording import recording_fps
    rec = recording_fps(recording) if recording is not None else None
    return float(rec) if rec is not None else DEFAULT_FPS


def _check(pred_dir: Path, fmt: str, out: Path) -> None:
    if fmt not in FORMATS:
        raise InputError(f"format '{fmt}' unknown; use one of {', '.join(FORMATS)}")
    need, suffixes = SOURCES[fmt]
    if not (pred_dir / need).is_file():
        raise InputError(f"'{pred_dir}' has no {need}; give a folder written by 'rgbddog predict --out'")
    if out.suffix.lower() not in suffixes:
        raise InputError(f"--out '{out}' must end in {' or '.join(suffixes)} for --format {fmt}")


def export_tracks(pred_dir, fmt: str, out, units: str = "mm", frame: str | None = None, recording=None,
                  fps: float | None = None) -> Path:
    """Write PRED's joints as `fmt` to `out`; returns the path. 'anipose' (.csv) and 'nwb' (.nwb): 3D from
    joints3d.csv in `frame` (see the module doc); 'dlc' (.csv, .h5) and 'sleap' (.h5 analysis, .slp): 2D from
    joints2d.csv. recording: the recording folder PRED came from (SLEAP's video, NWB's fps); fps: NWB's
    frame rate when PRED has no skeleton.bvh. Bad input raises InputError before anything is written."""
    pred_dir, out = Path(pred_dir), Path(out)
    _check(pred_dir, fmt, out)
    if fmt in ("anipose", "nwb"):
        return _export_3d(pred_dir, fmt, out, units, frame, recording, fps)
    frames, uv, score, _ = read_joints2d(pred_dir / "joints2d.csv")
    if fmt == "sleap":
        frames = _check_frames(frames)
        return write_sleap(out, sleap_labels(frames, uv, score, sleap_video(recording, frames)))
    if out.suffix.lower() == ".h5":
        return write_dlc_h5(out, frames, uv, score)
    return atomic_write_text(out, dlc_csv_text(frames, uv, score))


def _export_3d(pred_dir: Path, fmt: str, out: Path, units: str, frame, recording, fps) -> Path:
    name, T = choose_frame(pred_dir, frame)
    t = read_table(pred_dir / "joints3d.csv", ["frame"], ("x", "y", "z", "score"))
    frames, joints = t["frame"].astype(int), np.stack([t["x"], t["y"], t["z"]], -1)
    if fmt == "anipose":
        return atomic_write_text(out, anipose_csv_text(frames, joints, t["score"], t.get("fit_loss"),
                                                       t.get("flagged"), units, T))
    nwb = nwb_file(frames, to_frame(joints, T), t["score"], choose_fps(pred_dir, recording, fps), name)
    return write_nwb(out, nwb)
