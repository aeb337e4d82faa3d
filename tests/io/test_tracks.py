"""rgbddog export: Anipose 3D CSV and DeepLabCut 2D CSV/H5, read back the way those tools read them."""
import numpy as np
import pytest

from rgbddog.body.skeleton import JOINT_NAMES
from rgbddog.cli import main
from rgbddog.errors import InputError
from rgbddog.io.joints_csv import read_joints2d, write_joints2d, write_joints3d
from rgbddog.io.tracks import dlc_dataframe, export_tracks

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
            ([str(tmp_path), "--format", "sleap", "--out", str(tmp_path / "x.csv")], "sleap"),
            ([str(tmp_path), "--format", "anipose", "--units", "cm", "--out", str(tmp_path / "x.csv")], "cm")]:
        with pytest.raises(SystemExit) as e:
            main(["export", *args])
        assert e.value.code == 2
        err = capsys.readouterr().err
        assert needle in err, err
        if needle not in ("sleap", "cm"):                    # ours: one line; click's own usage errors: its format
            assert err.startswith("error: ") and len(err.strip().splitlines()) == 1, err
        assert not (tmp_path / "x.csv").exists() and not (tmp_path / "x.h5").exists()


def test_library_errors(tmp_path):
    with pytest.raises(InputError, match="format 'nwb' unknown"):
        export_tracks(tmp_path, "nwb", tmp_path / "x.csv")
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
