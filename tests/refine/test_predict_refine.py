"""predict --refine end to end on the bundled held-out sample, with the shipped prior and shape model."""
import json

import numpy as np

from rgbddog.cli import main
from rgbddog.shipped import prior_path, shape_model_path
from rgbddog.io.bvh import read_bvh
from rgbddog.io.joints_csv import read_gt, read_joints3d, read_table
from rgbddog.refine.shape import SHAPE_COEFFS


def _pa_mpjpe(pred_dir, gt_path):
    from rgbddog.eval.metrics import metrics_3d
    f, j, _ = read_joints3d(pred_dir / "joints3d.csv")
    fg, _, jg, _ = read_gt(gt_path)
    return metrics_3d(j, jg[np.searchsorted(fg, f)])["PA-MPJPE"]["All"]


def _check_floor_frame(out, joints, recording):
    """The default frame: y up, the floor (fitted from the depth) at y = 0, the dog above the origin."""
    from rgbddog.body.skeleton import JOINT_INDEX as J
    frame = json.loads((out / "frame.json").read_text())
    assert frame["frame"] == "floor"
    R = np.array(json.loads((recording / "intrinsics.json").read_text())["R_world_to_cam"])
    cos = np.clip(np.array(frame["floor_plane_camera"]["normal"]) @ (R @ [0, 1.0, 0]), -1, 1)
    paws = {p: joints[:, J[p], 1].min() for p in ("lToe", "rToe", "lFinger", "rFinger")}
    assert np.degrees(np.arccos(cos)) < 1.0
    # the truth's own toes are 0-2 cm above the rendered floor and its front finger joints 4-6 cm below it
    assert all(abs(paws[p]) < 0.03 for p in ("lToe", "rToe")) and all(-0.07 < paws[p] < 0.02 for p in ("lFinger", "rFinger"))
    assert (joints[:, J["head"], 1] > joints[:, J["lToe"], 1] + 0.1).all()            # y up
    assert np.abs(joints[:, 0, [0, 2]].mean(0)).max() < 1e-6                         # above the origin
    return (f"floor normal error {np.degrees(np.arccos(cos)):.4f} deg; paw min heights (m) "
            + ", ".join(f"{p} {h:.3f}" for p, h in paws.items()))


def test_refine_outputs_and_accuracy(recording, tmp_path, capsys):
    assert prior_path().stat().st_size < 5e6 and shape_model_path().stat().st_size < 8e6
    net, ref = tmp_path / "net", tmp_path / "ref"
    main(["predict", str(recording), "--out", str(net), "--refine", "none", "--no-overlays", "--video", "v.gif"])
    main(["predict", str(recording), "--out", str(ref), "--refine", "prior+mesh", "--no-overlays"])
    out = capsys.readouterr().out
    assert "skeleton.bvh" in out and "meshes/ (8 OBJ)" in out
    m = read_bvh(ref / "skeleton.bvh")
    assert m.quats.shape == (8, 43, 4) and np.isfinite(m.root_pos).all()
    floor = _check_floor_frame(ref, m.joints(), recording)
    assert abs(m.frame_time - 0.5) < 1e-9            # the recording's 2 fps (10 fps sample, every 5th frame)
    assert len(list((ref / "meshes").glob("*.obj"))) == 8
    data = (ref / "animation.glb").read_bytes()
    doc = json.loads(data[20:20 + int.from_bytes(data[12:16], "little")])       # the glb's JSON chunk
    times = doc["accessors"][doc["animations"][0]["samplers"][0]["input"]]
    assert times["count"] == 8 and abs(times["max"][0] - 3.5) < 1e-6       # 8 frames, 0.5 s apart
    from PIL import Image
    with Image.open(net / "v.gif") as gif:
        assert gif.n_frames == 8 and gif.info["duration"] == 500               # ms per frame at 2 fps
    shape = json.loads((ref / "shape.json").read_text())
    assert shape["shape"] == "estimate" and len(shape["coefficients"]) == SHAPE_COEFFS
    from rgbddog.body.params import dog_from_spec
    dog, coeffs = dog_from_spec(str(ref / "shape.json"))           # the same dog, as --shape takes it
    assert np.abs(dog.bone_lengths - shape["bone_lengths_m"]).max() < 1e-6 and len(coeffs) == SHAPE_COEFFS
    t = read_table(ref / "joints3d.csv", ["frame"], ("x", "y", "z", "score"))
    assert (t["flagged"] == 0).all() and (t["fit_loss"] > 0).all() and (t["fit_loss"] < 0.2).all()
    main(["evaluate", "--pred", str(ref), "--gt", str(recording / "gt.csv")])
    table = capsys.readouterr().out
    assert "network" in table and "refined" in table
    assert set(json.loads((ref / "metrics.json").read_text())) >= {"metrics", "network"}
    e_net, e_ref = _pa_mpjpe(net, recording / "gt.csv"), _pa_mpjpe(ref, recording / "gt.csv")
    print(f"corgi sample PA-MPJPE: network {e_net:.3f}, prior+mesh {e_ref:.3f}; {floor}")
    assert e_ref < e_net + 0.02


def test_refine_known_shape_and_bad_shape(recording, tmp_path, capsys):
    import pytest
    main(["predict", str(recording), "--out", str(tmp_path / "k"), "--shape", "corgi", "--no-overlays",
          "--no-meshes", "--warm-start", "--temporal", "0.5"])
    assert json.loads((tmp_path / "k" / "shape.json").read_text())["coefficients"] is None
    with pytest.raises(SystemExit) as e:
        main(["predict", str(recording), "--out", str(tmp_path / "bad"), "--shape", "wolfhound"])
    err = capsys.readouterr().err
    assert e.value.code == 2 and "unknown breed" in err and not (tmp_path / "bad").exists()
    (tmp_path / "p.npz").write_bytes(b"junk")
    with pytest.raises(SystemExit) as e:
        main(["predict", str(recording), "--out", str(tmp_path / "bad2"), "--prior", str(tmp_path / "p.npz")])
    assert e.value.code == 2 and "prior" in capsys.readouterr().err and not (tmp_path / "bad2").exists()
