"""The CLI as a user runs it: exit codes, one-line errors, files written or not."""
import json
import subprocess
import sys

import numpy as np
import pytest


def run(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "rgbddog", *args], capture_output=True, text=True, cwd=cwd)


def test_dog_list():
    r = run("dog", "list")
    assert r.returncode == 0
    names = r.stdout.split()
    assert len(names) >= 18 and "labrador" in names


def test_random_then_export(tmp_path):
    r = run("dog", "random", "--seed", "5", "--out", str(tmp_path / "p.json"))
    assert r.returncode == 0, r.stderr
    params = json.loads((tmp_path / "p.json").read_text())
    assert params["name"] == "random_5"
    r = run("dog", "export", str(tmp_path / "p.json"), "--out", str(tmp_path / "out"))
    assert r.returncode == 0, r.stderr
    for ext in ("obj", "bvh", "npz"):
        assert (tmp_path / "out" / f"random_5.{ext}").is_file()
    with np.load(tmp_path / "out" / "random_5.npz") as d:
        assert d["weights"].shape[1] == 43 and d["parents"].shape == (43,)
        assert d["faces"].max() < len(d["vertices"])
        n_vertices = len(d["vertices"])
    obj = (tmp_path / "out" / "random_5.obj").read_text()
    assert obj.count("\nv ") + obj.startswith("v ") == n_vertices


@pytest.mark.parametrize("content,needle", [
    ('{"withers_height": 5}', "out of range"),
    ('{"withers_height": ', "not valid JSON"),
    ('{"tail_lenght": 0.5}', "unknown dog parameter"),
    ('[1, 2]', "JSON object"),
])
def test_bad_params_json_one_line_exit_2_nothing_written(tmp_path, content, needle):
    (tmp_path / "p.json").write_text(content)
    r = run("dog", "export", str(tmp_path / "p.json"), "--out", str(tmp_path / "out"))
    assert r.returncode == 2
    assert needle in r.stderr and len(r.stderr.strip().splitlines()) == 1
    assert "Traceback" not in r.stderr
    assert not (tmp_path / "out").exists()


def test_unknown_breed(tmp_path):
    r = run("dog", "export", "wolfdog9000", "--out", str(tmp_path / "out"))
    assert r.returncode == 2 and "unknown breed" in r.stderr and "rgbddog dog list" in r.stderr
    assert not (tmp_path / "out").exists()


def test_missing_params_file(tmp_path):
    r = run("dog", "export", str(tmp_path / "nope.json"), "--out", str(tmp_path / "out"))
    assert r.returncode == 2 and "not found" in r.stderr


def test_shape_model_build_refuses_bad_out(tmp_path):
    r = run("shape-model", "build", "--out", str(tmp_path / "model.txt"))
    assert r.returncode == 2 and ".npz" in r.stderr


def test_motion_generate_and_view(tmp_path):
    r = run("motion", "generate", "tail_wag", "--dog", "jack_russell", "--seconds", "1", "--out", str(tmp_path / "w.bvh"))
    assert r.returncode == 0, r.stderr
    from rgbddog.io.bvh import read_bvh
    m = read_bvh(tmp_path / "w.bvh")
    assert m.num_frames == 61                               # frame 0 is the neutral pose
    r = run("motion", "view", str(tmp_path / "w.bvh"), "--dog", "jack_russell", "--out", str(tmp_path / "w.gif"),
            "--max-frames", "4")
    assert r.returncode == 0, r.stderr
    assert (tmp_path / "w.gif").read_bytes()[:6] in (b"GIF89a", b"GIF87a")


def test_motion_import_prints_the_error_last(tmp_path):
    from rgbddog.body.params import preset
    from rgbddog.body.dog import make_dog
    dog = make_dog(preset("beagle"))
    frames = np.repeat(dog.neutral_joints[None], 12, axis=0) + np.linspace(0, 0.2, 12)[:, None, None] * [0, 0, 1]
    from rgbddog.motion.mocap import MAPPED_OURS, MAPPED_SOURCE
    cap = np.zeros((12, 27, 3))
    cap[:, MAPPED_SOURCE] = frames[:, MAPPED_OURS]
    cap[:, 1] = frames[:, 0]
    (tmp_path / "c.txt").write_text("\n".join(",".join(f"{v:.5f}" for v in row) for row in cap.reshape(12, -1)))
    r = run("motion", "import", str(tmp_path / "c.txt"), "--out", str(tmp_path / "c.bvh"))
    assert r.returncode == 0, r.stderr
    last = r.stdout.strip().splitlines()[-1]
    assert last.startswith("retargeting error over mapped joints: mean") and last.endswith("mm")


@pytest.mark.parametrize("content,needle", [
    ("", "0 frame"),
    ("1,2,3\n", "expected 81"),
    ((",".join(["0.1"] * 80) + ",nan\n") * 3, "NaN"),
])
def test_motion_import_bad_input(tmp_path, content, needle):
    (tmp_path / "c.txt").write_text(content)
    r = run("motion", "import", str(tmp_path / "c.txt"), "--out", str(tmp_path / "c.bvh"))
    assert r.returncode == 2 and needle in r.stderr and "Traceback" not in r.stderr
    assert not (tmp_path / "c.bvh").exists()


def test_motion_generate_unknown_action(tmp_path):
    r = run("motion", "generate", "moonwalk", "--dog", "beagle", "--out", str(tmp_path / "m.bvh"))
    assert r.returncode == 2 and "unknown action" in r.stderr
    assert not (tmp_path / "m.bvh").exists()
