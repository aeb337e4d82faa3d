"""The shipped model end to end: render a held-out dog on the bundled held-out motion, predict, evaluate."""
import json
import shutil

import numpy as np
import pytest
from PIL import Image

from rgbddog.cli import main
from rgbddog.shipped import network_path


def run(args, capsys):
    with pytest.raises(SystemExit) as e:
        main(args)
    return e.value.code, capsys.readouterr()


def run_ok(args, capsys):
    main(args)
    return capsys.readouterr()


def test_shipped_model_accuracy(recording, tmp_path, capsys):
    assert network_path().is_file() and network_path().stat().st_size < 20e6
    pred = tmp_path / "pred"
    run_ok(["predict", str(recording), "--out", str(pred), "--refine", "none", "--video", "overlay.mp4"], capsys)
    assert (pred / "overlay.mp4").stat().st_size > 1000 and not list(pred.glob(".*tmp*"))
    header = (pred / "joints3d.csv").read_text().splitlines()[0].split(",")
    assert header[:5] == ["frame", "root_x", "root_y", "root_z", "root_score"] and header[1 + 43 * 4:] == ["flagged"]
    assert len(list((pred / "overlays").glob("*.png"))) == 8
    out = run_ok(["evaluate", "--pred", str(pred), "--gt", str(recording / "gt.csv")], capsys).out
    assert "PA-MPJPE" in out
    m = json.loads((pred / "metrics.json").read_text())["metrics"]
    # a corgi and a clip the model never saw, Kinect noise: measured PA-MPJPE 0.475, PA-PCK 3D 0.924 (bf16 on this CPU)
    assert m["PA-MPJPE"]["All"] < 0.58 and m["PA-PCK3D"]["All"] > 0.86, m["PA-MPJPE"]


def test_predict_options_are_the_config_fields():
    from dataclasses import fields
    from rgbddog.cli import cli
    from rgbddog.pipeline.config import PredictConfig, parse_scales
    options = {p.name: p for p in cli.commands["predict"].params}
    for f in fields(PredictConfig):                  # built from the fields: same names, same defaults
        default = options[f.name].default
        assert (parse_scales(default) if f.name == "scales" else default) == f.default, f.name
    parsed = cli.commands["predict"].make_context("predict", ["rec", "--out", "o", "--fps", "12.5", "--scales", "1"]).params
    assert parsed["fps"] == 12.5 and parsed["scales"] == (1.0,) and parsed["refine"] == PredictConfig.refine


def test_bad_inputs(recording, tmp_path, capsys):
    seq = tmp_path / "seq"
    shutil.copytree(recording, seq)
    depth = sorted((seq / "depth").glob("*.png"))
    Image.fromarray(np.full((424, 512), 90, np.uint8)).save(depth[1])            # an 8-bit image
    Image.fromarray(np.zeros((424, 512), np.uint8)).save(seq / "mask" / depth[2].name)   # an empty mask
    pred = tmp_path / "pred"
    err = run_ok(["predict", str(seq), "--out", str(pred), "--no-overlays", "--no-meshes", "--video", "v.gif"], capsys).err
    assert Image.open(pred / "v.gif").n_frames == 6
    assert "skipped frame" in err and "16-bit" in err and "empty mask" in err
    rows = (pred / "joints3d.csv").read_text().splitlines()
    assert len(rows) == 1 + 6 and len((pred / "skipped.csv").read_text().splitlines()) == 3
    code, cap = run(["predict", str(depth[1]), "--intrinsics", str(seq / "intrinsics.json"), "--out",
                     str(tmp_path / "p2")], capsys)
    assert code == 2 and "16-bit" in cap.err and "Traceback" not in cap.err and not (tmp_path / "p2").exists()
    for bad_scales in ("0.9,x", "0.1", ""):
        code, cap = run(["predict", str(seq), "--out", str(tmp_path / "p6"), "--scales", bad_scales], capsys)
        assert code == 2 and "--scales" in cap.err and "Traceback" not in cap.err and not (tmp_path / "p6").exists()
    code, cap = run(["predict", str(seq), "--out", str(tmp_path / "p5"), "--video", "v.avi"], capsys)
    assert code == 2 and ".mp4 or .gif" in cap.err and not (tmp_path / "p5").exists()
    (seq / "intrinsics.json").unlink()
    code, cap = run(["predict", str(seq), "--out", str(tmp_path / "p3")], capsys)
    assert code == 2 and "intrinsics" in cap.err
    bad = tmp_path / "bad.safetensors"
    bad.write_bytes(b"\x00" * 64)
    code, cap = run(["predict", str(recording), "--out", str(tmp_path / "p4"), "--model", str(bad)], capsys)
    assert code == 2 and "corrupt" in cap.err and not (tmp_path / "p4").exists()
    code, cap = run(["evaluate", "--pred", str(tmp_path), "--gt", str(recording / "gt.csv")], capsys)
    assert code == 2 and "not found" in cap.err


def test_out_is_one_transaction(recording, tmp_path, capsys):
    """A used --out is refused before any work; --overwrite replaces the earlier output whole (a stale
    --refine run's files do not stay beside a --refine none run's); the folder carries rgbddog.json."""
    pred = tmp_path / "pred"
    run_ok(["predict", str(recording), "--out", str(pred), "--refine", "prior", "--no-overlays", "--no-meshes"], capsys)
    assert (pred / "skeleton.bvh").is_file()
    info = json.loads((pred / "rgbddog.json").read_text())
    assert info["complete"] and info["config"]["refine"] == "prior" and info["frames"] == 8
    code, cap = run(["predict", str(recording), "--out", str(pred), "--refine", "none"], capsys)
    assert code == 2 and "not empty" in cap.err and "--overwrite" in cap.err
    run_ok(["predict", str(recording), "--out", str(pred), "--refine", "none", "--no-overlays", "--overwrite"], capsys)
    assert not (pred / "skeleton.bvh").exists() and not (pred / "joints3d_network.csv").exists()
    assert not list(tmp_path.glob(".pred*"))
    (pred / "notes.txt").write_text("the user's own file")        # not ours: never removed
    code, cap = run(["predict", str(recording), "--out", str(pred), "--overwrite"], capsys)
    assert code == 2 and "did not write" in cap.err and (pred / "notes.txt").is_file()
