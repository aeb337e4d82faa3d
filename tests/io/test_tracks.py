"""rgbddog export: Anipose 3D CSV, DeepLabCut 2D CSV/H5, SLEAP and NWB, read back the way those tools read them."""
import json

import numpy as np
import pytest

from rgbddog.body.skeleton import JOINT_NAMES
from rgbddog.camera import Intrinsics
from rgbddog.cli import main
from rgbddog.errors import InputError
from rgbddog.io.joints_csv import read_joints2d, read_joints3d, write_joints2d, write_joints3d
from rgbddog.io.recording import write_frame, write_intrinsics
from rgbddog.io.tracks import PLACEHOLDER_VIDEO, dlc_dataframe, edges, export_tracks
from rgbddog.segment.ground import floor_frame

pd = pytest.importorskip("pandas")

FRAMES = np.array([0, 1, 3])          # frame 2 skipped by predict


def _pred(tmp_path, refined=True):
    """A tiny PRED folder with fake joints; refined: fit_loss and flagged columns (frame 3 flagged)."""
    rng = np.random.default_rng(0)
    j3 = rng.uniform(-0.5, 0.5, (3, 43, 3)) + [0, 0, 2.0]
    uv = rng.uniform(0, 500, (3, 43, 2))
    s = rng.uniform(0, 1, (3, 43))
    extra = {"fit_loss": np.array([0.012, 0.02, 0.5]), "flagged": np.array([0, 0, 1])} if refined else None
    write_joints3d(tmp_path / "joints3d.csv", FRAMES, j3, s, extra)
    write_joints2d(tmp_path / "joints2d.csv", FRAMES, uv, s, np.full(3, 900))
    return j3, uv, s


@pytest.mark.parametrize("units,k", [("mm", 1000.0), ("m", 1.0)])
def test_anipose_csv_read_as_anipose_does(tmp_path, units, k):
    j3, _, s = _pred(tmp_path)
    out = export_tracks(tmp_path, "anipose", tmp_path / "pose3d.csv", units)
    data = pd.read_csv(out)                                  # as anipose compute_angles / filter_3d / project_2d
    bodyparts = [c.replace("_error", "") for c in data.columns if "_error" in c]
    assert bodyparts == list(JOINT_NAMES)
    assert list(data["fnum"]) == list(FRAMES)
    pts = np.stack([np.array(data[[bp + "_x", bp + "_y", bp + "_z"]]) for bp in bodyparts], 1)
    np.testing.assert_allclose(pts, j3 * k, atol=1e-6 * k)
    np.testing.assert_allclose(np.stack([data[bp + "_score"] for bp in bodyparts], 1), s, atol=1e-6)
    assert (data[[bp + "_ncams" for bp in bodyparts]] == 1).all().all()
    err = np.array(data["nose_error"])
    np.testing.assert_allclose(err[:2], [0.012 * k, 0.02 * k])
    assert np.isnan(err[2])                                  # flagged frame: Anipose drops NaN-error points
    M = np.array([[data[f"M_{i}{j}"].mean() for j in range(3)] for i in range(3)])
    assert np.array_equal(M, np.eye(3)) and all((data[f"center_{i}"] == 0).all() for i in range(3))


def test_anipose_error_without_refinement_is_zero(tmp_path):
    _pred(tmp_path, refined=False)
    data = pd.read_csv(export_tracks(tmp_path, "anipose", tmp_path / "p.csv"))
    assert (data[[f"{j}_error" for j in JOINT_NAMES]] == 0).all().all()


def _check_dlc(df, uv, s):
    assert list(df.columns.names) == ["scorer", "bodyparts", "coords"]
    assert df.columns.get_level_values("scorer").unique().tolist() == ["rgbddog"]
    assert df.columns.get_level_values("bodyparts").unique().tolist() == list(JOINT_NAMES)
    assert list(df.index) == [0, 1, 2, 3]                    # dense: row k is frame k
    scorer = df.columns.levels[0][0]
    d = df[scorer]                                           # as anipose triangulate / DLC tools index it
    got = np.stack([np.array(d.loc[:, (j, ("x", "y"))]) for j in JOINT_NAMES], 1)
    np.testing.assert_allclose(got[FRAMES], uv, atol=1e-3)
    assert np.isnan(got[2]).all() and d.loc[2].isna().all()
    np.testing.assert_allclose(np.stack([d[(j, "likelihood")] for j in JOINT_NAMES], 1)[FRAMES], s, atol=1e-3)


def test_dlc_csv_read_as_deeplabcut_does(tmp_path):
    _, uv, s = _pred(tmp_path)
    out = export_tracks(tmp_path, "dlc", tmp_path / "videoDLC_rgbddog.csv")
    df = pd.read_csv(out, header=[0, 1, 2], index_col=0)
    _check_dlc(df, uv, s)
    lines = out.read_text().splitlines()
    assert lines[0].startswith("scorer,rgbddog,") and lines[2].startswith("coords,x,y,likelihood,")
    frames, uv2, s2, _ = read_joints2d(tmp_path / "joints2d.csv")
    assert lines[:3] == dlc_dataframe(frames, uv2, s2).to_csv().splitlines()[:3]   # the header pandas writes


def test_dlc_h5_read_as_deeplabcut_does(tmp_path):
    pytest.importorskip("tables")
    _, uv, s = _pred(tmp_path)
    out = export_tracks(tmp_path, "dlc", tmp_path / "videoDLC_rgbddog.h5")
    df = pd.read_hdf(out, key="df_with_missing")
    _check_dlc(df, uv, s)
    csv = pd.read_csv(export_tracks(tmp_path, "dlc", tmp_path / "v.csv"), header=[0, 1, 2], index_col=0)
    np.testing.assert_allclose(df.to_numpy(), csv.to_numpy(), atol=1e-6, equal_nan=True)


def test_cli_export_and_bad_input(tmp_path, capsys):
    _pred(tmp_path)
    main(["export", str(tmp_path), "--format", "anipose", "--units", "m", "--out", str(tmp_path / "a.csv")])
    assert (tmp_path / "a.csv").is_file() and "wrote" in capsys.readouterr().out
    empty = tmp_path / "empty"
    empty.mkdir()
    for args, needle in [
            ([str(empty), "--format", "dlc", "--out", str(tmp_path / "x.csv")], "no joints2d.csv"),
            ([str(empty), "--format", "anipose", "--out", str(tmp_path / "x.csv")], "no joints3d.csv"),
            ([str(tmp_path), "--format", "anipose", "--out", str(tmp_path / "x.h5")], "must end in .csv"),
            ([str(tmp_path), "--format", "c3d", "--out", str(tmp_path / "x.csv")], "c3d"),
            ([str(tmp_path), "--format", "sleap", "--out", str(tmp_path / "x.csv")], "must end in .h5 or .slp"),
            ([str(tmp_path), "--format", "nwb", "--out", str(tmp_path / "x.h5")], "must end in .nwb"),
            ([str(tmp_path), "--format", "nwb", "--frame", "floor", "--out", str(tmp_path / "x.nwb")],
             "no floor frame"),
            ([str(tmp_path), "--format", "anipose", "--units", "cm", "--out", str(tmp_path / "x.csv")], "cm")]:
        with pytest.raises(SystemExit) as e:
            main(["export", *args])
        assert e.value.code == 2
        err = capsys.readouterr().err
        assert needle in err, err
        if needle not in ("c3d", "cm"):                    # ours: one line; click's own usage errors: its format
            assert err.startswith("error: ") and len(err.strip().splitlines()) == 1, err
        assert not any((tmp_path / f"x{e}").exists() for e in (".csv", ".h5", ".nwb"))


def test_library_errors(tmp_path):
    with pytest.raises(InputError, match="format 'c3d' unknown"):
        export_tracks(tmp_path, "c3d", tmp_path / "x.csv")
    with pytest.raises(InputError, match="no joints2d.csv"):
        export_tracks(tmp_path / "missing", "sleap", tmp_path / "x.h5")
    _pred(tmp_path)
    with pytest.raises(InputError, match="units"):
        export_tracks(tmp_path, "anipose", tmp_path / "x.csv", units="inch")
    assert not (tmp_path / "x.csv").exists()


def test_h5_without_pandas_names_the_extra(tmp_path, monkeypatch):
    _pred(tmp_path)
    monkeypatch.setitem(__import__("sys").modules, "pandas", None)      # as if not installed
    with pytest.raises(InputError, match=r"pip install 'rgbddog\[export\]'"):
        export_tracks(tmp_path, "dlc", tmp_path / "x.h5")
    assert not (tmp_path / "x.h5").exists()
    export_tracks(tmp_path, "dlc", tmp_path / "x.csv")                   # the CSVs need no pandas
    export_tracks(tmp_path, "anipose", tmp_path / "y.csv")


# ------------------------------------------------------------------ floor frame, SLEAP, NWB

BVH = ("HIERARCHY\nROOT root\n{\n OFFSET 0 0 0\n CHANNELS 3 Xposition Yposition Zposition\n End Site\n {\n"
       "  OFFSET 0 1 0\n }\n}\nMOTION\nFrames: 1\nFrame Time: 0.04\n0 0 0\n")


def _floor(tmp_path):
    """frame.json as predict writes it with a floor: a tilted floor 1.2 m below the camera."""
    n = np.array([0.0, -np.cos(0.3), np.sin(0.3)])              # floor normal towards the camera
    T = floor_frame(n, 1.2, np.array([0.1, 0.3, 2.0]))
    (tmp_path / "frame.json").write_text(json.dumps({"frame": "floor", "cam_to_world": T.tolist(),
                                                     "floor_plane_camera": {"normal": n.tolist(), "d_m": 1.2}}))
    return T


def _recording(tmp_path, numbers=range(4), fps=15.0):
    rec = tmp_path / "rec"
    for f in numbers:
        write_frame(rec, f, np.full((16, 16), 2.0), np.zeros((16, 16), bool))
    write_intrinsics(rec, Intrinsics(16, 16, 20.0, 20.0, 8.0, 8.0), fps=fps)
    return rec


@pytest.mark.parametrize("units,k", [("mm", 1000.0), ("m", 1.0)])
def test_anipose_floor_frame_maps_back_as_anipose_does(tmp_path, units, k):
    j3, _, _ = _pred(tmp_path)
    T = _floor(tmp_path)
    data = pd.read_csv(export_tracks(tmp_path, "anipose", tmp_path / "p.csv", units))   # default: floor
    pts = np.stack([np.array(data[[j + "_x", j + "_y", j + "_z"]]) for j in JOINT_NAMES], 1)   # (F, 43, 3)
    np.testing.assert_allclose(pts / k, j3 @ T[:3, :3].T + T[:3, 3], atol=1e-6)
    M = np.array([[data[f"M_{i}{j}"].mean() for j in range(3)] for i in range(3)])
    center = np.array([data[f"center_{i}"].mean() for i in range(3)])
    back = (pts.reshape(-1, 3) + center).dot(np.linalg.inv(M.T))          # anipose project_2d's inverse
    np.testing.assert_allclose(back.reshape(j3.shape), j3 * k, atol=1e-6 * k)
    cam = pd.read_csv(export_tracks(tmp_path, "anipose", tmp_path / "c.csv", units, frame="camera"))
    np.testing.assert_allclose(cam["nose_x"], j3[:, JOINT_NAMES.index("nose"), 0] * k, atol=1e-6 * k)
    assert (cam["M_00"] == 1).all() and (cam["center_1"] == 0).all()


def test_bad_frame_json(tmp_path):
    _pred(tmp_path)
    (tmp_path / "frame.json").write_text("{not json")
    with pytest.raises(InputError, match="frame.json"):
        export_tracks(tmp_path, "anipose", tmp_path / "p.csv")
    (tmp_path / "frame.json").write_text(json.dumps({"frame": "camera (no floor found)", "cam_to_world": None}))
    data = pd.read_csv(export_tracks(tmp_path, "anipose", tmp_path / "p.csv"))          # no floor: camera
    assert (data["M_00"] == 1).all()
    with pytest.raises(InputError, match="no floor frame"):
        export_tracks(tmp_path, "anipose", tmp_path / "q.csv", frame="floor")
    assert not (tmp_path / "q.csv").exists()


@pytest.mark.parametrize("suffix", [".h5", ".slp"])
def test_sleap_read_back_with_sleap_io(tmp_path, suffix):
    sio = pytest.importorskip("sleap_io")
    _pred(tmp_path)
    _, uv, s, _ = read_joints2d(tmp_path / "joints2d.csv")   # as stored (scores to 3 decimals)
    out = export_tracks(tmp_path, "sleap", tmp_path / f"dog{suffix}")
    labels = sio.load_analysis_h5(str(out)) if suffix == ".h5" else sio.load_slp(str(out))
    assert labels.skeletons[0].node_names == list(JOINT_NAMES)
    assert sorted(labels.skeletons[0].edge_inds) == sorted(edges())
    assert [t.name for t in labels.tracks] == ["dog"]
    assert [lf.frame_idx for lf in labels.labeled_frames] == list(FRAMES)
    assert labels.videos[0].filename == PLACEHOLDER_VIDEO
    for lf, p, sc in zip(labels.labeled_frames, uv, s):
        (inst,) = lf.instances
        np.testing.assert_allclose(inst.numpy(), p, atol=1e-3)
        np.testing.assert_allclose(inst.numpy(scores=True)[:, 2], sc, atol=1e-5)
        assert inst.track.name == "dog" and abs(inst.score - sc.mean()) < 1e-5
    if suffix == ".h5":                                      # the analysis layout: frames 0..last
        arr = labels.numpy(return_confidence=True)           # (frames, tracks, nodes, 3)
        assert arr.shape == (4, 1, 43, 3) and np.isnan(arr[2, 0, :, :2]).all()


@pytest.mark.parametrize("suffix", [".h5", ".slp"])
def test_sleap_video_is_the_recording(tmp_path, suffix):
    sio = pytest.importorskip("sleap_io")
    _pred(tmp_path)
    rec = _recording(tmp_path)

    def video(r, name):
        out = export_tracks(tmp_path, "sleap", tmp_path / f"{name}{suffix}", recording=r)
        labels = sio.load_analysis_h5(str(out)) if suffix == ".h5" else sio.load_slp(str(out))
        assert [lf.frame_idx for lf in labels.labeled_frames] == list(FRAMES)
        return labels.videos[0]
    v = video(rec, "d")
    assert v.filename == str((rec / "depth").resolve())
    v.open()                                                 # sleap_io reads the folder as an image sequence
    assert v.shape[:3] == (4, 16, 16)
    v.close()
    odd = _recording(tmp_path / "odd", FRAMES)                # no 000002.png: SLEAP's image 2 would be frame 3
    assert video(odd, "e").filename == PLACEHOLDER_VIDEO
    short = _recording(tmp_path / "short", range(2))          # frame 3 is not in it
    with pytest.raises(InputError, match="no frame 3"):
        export_tracks(tmp_path, "sleap", tmp_path / f"f{suffix}", recording=short)
    assert not (tmp_path / f"f{suffix}").exists()


def _read_nwb(path):
    from pynwb import NWBHDF5IO
    with NWBHDF5IO(str(path), "r") as io:
        nwb = io.read()
        pose = nwb.processing["behavior"]["PoseEstimation"]
        series = {n: pose.pose_estimation_series[n] for n in JOINT_NAMES}
        data = np.stack([series[n].data[:] for n in JOINT_NAMES], 1)          # (F, 43, 3)
        conf = np.stack([series[n].confidence[:] for n in JOINT_NAMES], 1)
        sk = nwb.processing["behavior"]["Skeletons"].skeletons["dog"]
        return (data, conf, series["nose"].timestamps[:], series["nose"].unit, series["nose"].reference_frame,
                list(sk.nodes[:]), sk.edges[:].tolist(), pose.skeleton.name)


@pytest.mark.parametrize("frame", ["floor", "camera"])
def test_nwb_read_back_with_pynwb(tmp_path, frame):
    pytest.importorskip("pynwb")
    pytest.importorskip("ndx_pose")
    _pred(tmp_path)
    _, j3, s = read_joints3d(tmp_path / "joints3d.csv")        # as stored
    T = _floor(tmp_path)
    (tmp_path / "skeleton.bvh").write_text(BVH)                 # predict's frame time: 0.04 s (25 fps)
    out = export_tracks(tmp_path, "nwb", tmp_path / "dog.nwb", frame=None if frame == "floor" else frame)
    data, conf, t, unit, ref, nodes, sk_edges, sk_name = _read_nwb(out)
    want = j3 @ T[:3, :3].T + T[:3, 3] if frame == "floor" else j3
    np.testing.assert_allclose(data, want, atol=1e-9)
    np.testing.assert_allclose(conf, s)
    np.testing.assert_allclose(t, FRAMES * 0.04)
    assert unit == "m" and ref.startswith(f"rgbddog {frame} frame")
    assert nodes == list(JOINT_NAMES) and sorted(map(tuple, sk_edges)) == sorted(edges()) and sk_name == "dog"


def test_nwb_fps_from_option_or_recording(tmp_path):
    pytest.importorskip("pynwb")
    pytest.importorskip("ndx_pose")
    _pred(tmp_path, refined=False)
    rec = _recording(tmp_path, fps=15.0)
    np.testing.assert_allclose(_read_nwb(export_tracks(tmp_path, "nwb", tmp_path / "a.nwb", recording=rec))[2],
                               FRAMES / 15.0)
    np.testing.assert_allclose(_read_nwb(export_tracks(tmp_path, "nwb", tmp_path / "b.nwb", fps=10.0))[2],
                               FRAMES / 10.0)
    np.testing.assert_allclose(_read_nwb(export_tracks(tmp_path, "nwb", tmp_path / "c.nwb"))[2], FRAMES / 30.0)
    assert _read_nwb(tmp_path / "c.nwb")[4].startswith("rgbddog camera frame")     # no frame.json
    with pytest.raises(InputError, match="fps"):
        export_tracks(tmp_path, "nwb", tmp_path / "d.nwb", fps=0.0)
    assert not (tmp_path / "d.nwb").exists()


@pytest.mark.parametrize("fmt,suffix,module", [("sleap", ".h5", "sleap_io"), ("sleap", ".slp", "sleap_io"),
                                               ("nwb", ".nwb", "pynwb"), ("nwb", ".nwb", "ndx_pose")])
def test_missing_library_names_the_extra(tmp_path, monkeypatch, fmt, suffix, module):
    _pred(tmp_path)
    monkeypatch.setitem(__import__("sys").modules, module, None)      # as if not installed
    extra = "sleap" if fmt == "sleap" else "export"
    with pytest.raises(InputError, match=rf"pip install 'rgbddog\[{extra}\]'") as e:
        export_tracks(tmp_path, fmt, tmp_path / f"x{suffix}")
    assert len(str(e.value).splitlines()) == 1
    assert not (tmp_path / f"x{suffix}").exists()


def test_cli_sleap_and_nwb(tmp_path, capsys):
    pytest.importorskip("sleap_io")
    pytest.importorskip("pynwb")
    _pred(tmp_path)
    _floor(tmp_path)
    rec = _recording(tmp_path)
    main(["export", str(tmp_path), "--format", "sleap", "--recording", str(rec), "--out", str(tmp_path / "s.h5")])
    main(["export", str(tmp_path), "--format", "nwb", "--frame", "camera", "--fps", "12",
          "--out", str(tmp_path / "n.nwb")])
    out = capsys.readouterr().out
    assert "s.h5" in out and "n.nwb" in out
    np.testing.assert_allclose(_read_nwb(tmp_path / "n.nwb")[2], FRAMES / 12.0)
