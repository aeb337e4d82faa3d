"""Gait analysis on generated walks and trots whose footfall plans the generator knows (ground truth from
`motion.generate._Plan.feet`), seen from a camera so the floor has to be fitted."""
import json

import numpy as np
import pytest

from rgbddog.body.dog import make_dog
from rgbddog.body.params import preset
from rgbddog.camera import orbit_pose
from rgbddog.cli import main
from rgbddog.errors import InputError
from rgbddog.gait import analyse_gait, name_gait, read_frame_time
from rgbddog.io.joints_csv import write_joints3d
from rgbddog.motion.generate import _GAITS, _TABLE, ActionSpec, _Plan, generate

CASES = [("beagle", "walk"), ("beagle", "trot"), ("great_dane", "walk"), ("great_dane", "trot")]


@pytest.fixture(scope="module")
def clips():
    """(dog, action) -> (camera-frame joints at 30 fps, planted (F, 4) at 30 fps, stride m, speed m/s, Hz)."""
    out, dogs = {}, {}
    for name, action in CASES:
        dog = dogs.setdefault(name, make_dog(preset(name)))
        spec = ActionSpec(action, seconds=4.0, fps=30.0).validate()    # a sensor's rate (and half the IK)
        motion, _ = generate(dog, spec)
        plan = _Plan(dog, spec, _TABLE[action])
        _, planted = plan.feet(plan.speed, plan.turn, plan.gait)
        stride = _GAITS[action]["stride"] * plan.leg
        X = motion.joints()
        R, t = orbit_pose(X[0, 0] * [1, 0, 1], 0.0, 60, 25, 3.0)   # camera ahead-left, 25 degrees up
        out[name, action] = (X @ R.T + t, planted, stride, plan.speed, plan.speed / stride)
    return out


def _events(b):
    d = np.diff(b.astype(int))
    return np.flatnonzero(d == 1) + 1, np.flatnonzero(d == -1) + 1


@pytest.mark.parametrize("case", CASES, ids=lambda c: "-".join(c))
def test_footfalls_strides_and_name_match_the_plan(clips, case):
    X, planted, stride, speed, hz = clips[case]
    g = analyse_gait(X, 30.0)
    assert g.name == case[1]
    assert abs(g.stride_length / stride - 1) < 0.05
    assert abs(g.speed_mps / speed - 1) < 0.05
    assert abs(g.cadence / (60 * hz) - 1) < 0.05
    F = len(X)
    for k in range(4):
        for det, gt_all in zip((g.touchdowns[k], g.liftoffs[k]), _events(planted[:, k])):
            gt = gt_all[(gt_all > 1) & (gt_all < F - 2)]           # an event on the clip's edge cannot be seen
            det = np.asarray(det)
            assert len(det) and all(np.abs(det - e).min() <= 1 for e in gt), (k, det, gt)
            assert all(np.abs(gt_all - d).min() <= 1 for d in det), (k, det, gt_all)
    assert abs(g.duty_factor - _GAITS[case[1]]["duty"]) < 0.08


@pytest.mark.parametrize("case", CASES, ids=lambda c: "-".join(c))
def test_one_centimetre_noise_still_names_the_gait(clips, case):
    X, _, stride, _, _ = clips[case]
    g = analyse_gait(X + np.random.default_rng(1).normal(0, 0.01, X.shape), 30.0)
    assert g.name == case[1]
    assert abs(g.stride_length / stride - 1) < 0.05


def test_names_of_other_footfall_patterns():
    assert name_gait(dict(LF=0.0, RF=0.5, RH=0.5), 0.5) == "pace"
    assert name_gait(dict(LF=0.5, RF=0.0, RH=0.5), 0.4) == "trot"
    assert name_gait(dict(LF=0.75, RF=0.25, RH=0.5), 0.6) == "walk"
    assert name_gait(dict(LF=0.6, RF=0.3, RH=0.6), 0.4) == "canter"     # RH with LF: three beats
    assert name_gait(dict(LF=0.5, RF=0.6, RH=0.1), 0.3) == "gallop"


def test_cli_writes_the_report(clips, tmp_path):
    X, _, stride, _, _ = clips["beagle", "trot"]
    pred, out = tmp_path / "pred", tmp_path / "gait"
    pred.mkdir()
    write_joints3d(pred / "joints3d.csv", np.arange(len(X)), X, np.ones(X.shape[:2]))
    main(["gait", str(pred), "--out", str(out)])
    for f in ("gait.json", "footfalls.csv", "angles.csv", "footfalls.png", "angles.png"):
        assert (out / f).stat().st_size > 0
    rep = json.loads((out / "gait.json").read_text())
    assert rep["gait"] == "trot" and rep["fps"] == 30.0
    assert abs(rep["stride_length_m"] / stride - 1) < 0.05
    assert set(rep["paws"]) == {"LF", "RF", "LH", "RH"} and 0.3 < rep["paws"]["LF"]["duty_factor"] < 0.6
    head = (out / "angles.csv").read_text().splitlines()
    assert head[0].startswith("frame,time_s,l_shoulder_deg") and len(head) == len(X) + 1
    ang = np.array([[float(v) for v in ln.split(",")[2:]] for ln in head[1:]])
    assert np.all((ang > 20) & (ang <= 180))


def test_frame_rate_from_the_bvh(tmp_path):
    (tmp_path / "skeleton.bvh").write_text("HIERARCHY\nMOTION\nFrames: 2\nFrame Time: 0.01666667\n")
    assert abs(1 / read_frame_time(tmp_path / "skeleton.bvh") - 60) < 1e-3
    assert read_frame_time(tmp_path / "missing.bvh") is None


def test_bad_input_is_one_line(clips, tmp_path, capsys):
    with pytest.raises(SystemExit) as e:
        main(["gait", str(tmp_path / "nope"), "--out", str(tmp_path / "o")])
    assert e.value.code == 2 and "not found" in capsys.readouterr().err
    X = clips["beagle", "walk"][0]
    with pytest.raises(InputError, match="too few"):
        analyse_gait(X[:5], 30.0)
    still = np.repeat(X[:1], 60, 0) + np.random.default_rng(0).normal(0, 0.001, (60,) + X.shape[1:])
    with pytest.raises(InputError):
        analyse_gait(still, 30.0)
    assert not (tmp_path / "o").exists()
