"""Issue 16: bad files give one line naming the file and the fix, exit code 2, no traceback, nothing
written; anything else that escapes a command is one 'internal error' line and exit code 1."""
import json
import os

import numpy as np
import pytest

from rgbddog.cli import main
from rgbddog.errors import InputError
from rgbddog.shipped import asset_path

SAMPLE_BVH = os.path.join(os.path.dirname(__file__), "..", "samples", "corgi_walk03.bvh")


def run(argv, capsys, env=None, monkeypatch=None):
    for k, v in (env or {}).items():
        monkeypatch.setenv(k, v)
    with pytest.raises(SystemExit) as e:
        main(argv)
    cap = capsys.readouterr()
    return e.value.code, cap.err


def one_line_error(code, err, *needles):
    assert code == 2, err
    assert len(err.strip().splitlines()) == 1 and err.startswith("error: "), err
    assert "Traceback" not in err and "internal error" not in err
    for n in needles:
        assert n in err, (n, err)


def _variants(tmp_path, src, suffix):
    """empty, random bytes, a truncated copy of a valid file, a folder where the file should be."""
    data = src.read_bytes()
    out = {}
    for name, b in (("empty", b""), ("random", np.random.default_rng(0).bytes(2000)), ("truncated", data[:len(data) // 2])):
        p = tmp_path / f"{name}{suffix}"
        p.write_bytes(b)
        out[name] = p
    (tmp_path / f"folder{suffix}").mkdir()
    out["folder"] = tmp_path / f"folder{suffix}"
    return out


# ---------------------------------------------------------------- pose prior npz

@pytest.fixture(scope="module")
def prior_arrays():
    with np.load(asset_path("rgbddog_prior.npz")) as f:
        return {k: f[k] for k in f.files}


@pytest.mark.parametrize("kind,needle", [("empty", "empty (0 bytes"), ("random", "not an .npz"),
                                         ("truncated", "truncated"), ("folder", "is a folder")])
def test_prior_file_damage(tmp_path, kind, needle):
    from rgbddog.prior.pose_prior import load_prior
    p = _variants(tmp_path, asset_path("rgbddog_prior.npz"), ".npz")[kind]
    with pytest.raises(InputError, match="pose prior") as e:
        load_prior(p)
    assert needle in str(e.value) and str(p) in str(e.value) and "rgbddog prior train" in str(e.value)


@pytest.mark.parametrize("change,needle", [
    (lambda d: d.pop("rows"), "no 'rows'"),
    (lambda d: d.update(rows=d["rows"].ravel()), "'rows' has shape"),
    (lambda d: d.update(rows=d["rows"].astype(str)), "dtype"),
    (lambda d: d.update(mean=d["mean"][:5]), "'mean' has shape"),
    (lambda d: d.update({"root.A": d["root.A"][:3]}), "'root.A' has shape"),
    (lambda d: d.update({"tail.A": d["tail.A"] * np.nan}), "NaN/inf"),
    (lambda d: d.update(std=np.zeros_like(d["std"])), "'std'"),
    (lambda d: d.update({"root.bc_len": np.zeros(3)}), "'root.bc_len' has shape"),
    (lambda d: d.update(rows=np.array([{"a": 1}] * 2, dtype=object)), "pickle"),
])
def test_prior_wrong_contents(tmp_path, prior_arrays, change, needle):
    from rgbddog.prior.pose_prior import load_prior
    d = dict(prior_arrays)
    change(d)
    np.savez(tmp_path / "p.npz", **d)
    with pytest.raises(InputError, match="pose prior") as e:
        load_prior(tmp_path / "p.npz")
    assert needle in str(e.value)


def test_prior_cli_truncated(tmp_path, capsys):
    p = _variants(tmp_path, asset_path("rgbddog_prior.npz"), ".npz")["truncated"]
    code, err = run(["prior", "samples", "--prior", str(p), "-n", "1", "--out", str(tmp_path / "s.png")], capsys)
    one_line_error(code, err, str(p), "truncated")
    assert not (tmp_path / "s.png").exists()


# ---------------------------------------------------------------- shape model npz

@pytest.mark.parametrize("kind,needle", [("empty", "empty (0 bytes"), ("random", "not an .npz"),
                                         ("truncated", "truncated"), ("folder", "is a folder")])
def test_shape_model_damage_through_the_env_variable(tmp_path, capsys, monkeypatch, kind, needle):
    """RGBDDOG_SHAPE_MODEL is read wherever a shape.json with coefficients is built (dog export, --dog, --shape)."""
    p = _variants(tmp_path, asset_path("rgbddog_shape_model.npz"), ".npz")[kind]
    spec = tmp_path / "shape.json"
    spec.write_text(json.dumps({"shape": "estimate", "coefficients": [0.5, -0.2]}))
    code, err = run(["dog", "export", str(spec), "--out", str(tmp_path / "out")], capsys,
                    {"RGBDDOG_SHAPE_MODEL": str(p)}, monkeypatch)
    one_line_error(code, err, "shape model", str(p), needle, "rgbddog shape-model build")
    assert not (tmp_path / "out").exists()


@pytest.fixture(scope="module")
def shape_arrays():
    with np.load(asset_path("rgbddog_shape_model.npz")) as f:
        return {k: f[k] for k in f.files}


@pytest.mark.parametrize("change,needle", [
    (lambda d: d.pop("mean"), "no 'mean'"),
    (lambda d: d.update(mean=d["mean"][:10]), "'mean' has shape"),
    (lambda d: d.update(faces=d["faces"].astype(float)), "'faces' has dtype"),
    (lambda d: d.update(faces=d["faces"] + 10 ** 6), "'faces' index"),
    (lambda d: d.update(weights=d["weights"][:, :5]), "'weights' has shape"),
    (lambda d: d.update(components=np.full_like(d["components"], np.inf)), "NaN/inf"),
    (lambda d: d.update(meta=np.array("[1]")), "not an rgbddog-shape-model"),
    (lambda d: d.update(meta=np.array([{"format": 1}], dtype=object)), "pickle"),
])
def test_shape_model_wrong_contents(tmp_path, shape_arrays, change, needle):
    from rgbddog.body.shape_model import ShapeModel, ShapeModelError
    d = dict(shape_arrays)
    change(d)
    np.savez(tmp_path / "s.npz", **d)
    with pytest.raises(ShapeModelError) as e:
        ShapeModel.load(tmp_path / "s.npz")
    assert needle in str(e.value) and str(tmp_path / "s.npz") in str(e.value)


# ---------------------------------------------------------------- network weights

@pytest.fixture(scope="module")
def tiny_net():
    from rgbddog.net.config import HourglassConfig
    from rgbddog.net.model import StackedHourglass
    return StackedHourglass(HourglassConfig(stacks=1, features=8, depth=1, input_size=32, depth_coding="relative"))


def _save_state(path, net, state=None, config=None):
    from dataclasses import asdict
    from safetensors.torch import save_file
    state = state if state is not None else {k: v.clone().contiguous() for k, v in net.state_dict().items()}
    save_file(state, str(path), metadata={"config": json.dumps(config or asdict(net.cfg))})
    return path


def test_model_nan_weights(tmp_path, tiny_net):
    from rgbddog.net.model import load_model
    state = {k: v.clone().contiguous() for k, v in tiny_net.state_dict().items()}
    state["stem.0.weight"].view(-1)[3] = float("nan")
    with pytest.raises(InputError, match="model weights contain NaN/inf") as e:
        load_model(_save_state(tmp_path / "m.safetensors", tiny_net, state))
    assert "the file is corrupt or training diverged" in str(e.value)


def test_model_other_architecture(tmp_path, tiny_net):
    from rgbddog.net.model import load_model
    state = {"x." + k: v.clone().contiguous() for k, v in tiny_net.state_dict().items()}
    with pytest.raises(InputError, match="do not fit the architecture"):
        load_model(_save_state(tmp_path / "m.safetensors", tiny_net, state))
    from dataclasses import asdict
    with pytest.raises(InputError, match="do not fit the architecture"):      # config names wider layers
        load_model(_save_state(tmp_path / "w.safetensors", tiny_net, config=asdict(tiny_net.cfg) | {"features": 16}))
    with pytest.raises(InputError, match="outside"):                          # no 100 GB model from a bad config
        load_model(_save_state(tmp_path / "h.safetensors", tiny_net, config=asdict(tiny_net.cfg) | {"features": 10 ** 7}))


def test_model_checkpoint_loads_weights_only(tmp_path, tiny_net):
    import torch
    from dataclasses import asdict
    from rgbddog.net.model import load_model

    class Payload:
        def __reduce__(self):
            return (os.system, ("echo ran > " + str(tmp_path / "ran"),))
    torch.save({"model": tiny_net.state_dict(), "model_config": asdict(tiny_net.cfg), "x": Payload()}, tmp_path / "c.pt")
    with pytest.raises(InputError, match="weights-only"):
        load_model(tmp_path / "c.pt")
    assert not (tmp_path / "ran").exists()
    torch.save({"model": tiny_net.state_dict(), "model_config": asdict(tiny_net.cfg)}, tmp_path / "ok.pt")
    assert load_model(tmp_path / "ok.pt").cfg == tiny_net.cfg
    data = (tmp_path / "ok.pt").read_bytes()
    (tmp_path / "t.pt").write_bytes(data[:len(data) // 2])
    with pytest.raises(InputError, match="corrupt or truncated"):
        load_model(tmp_path / "t.pt")


@pytest.mark.parametrize("kind,needle", [("empty", "empty (0 bytes"), ("random", "corrupt"),
                                         ("truncated", "corrupt or truncated"), ("folder", "is a folder")])
def test_model_file_damage(tmp_path, tiny_net, kind, needle):
    from rgbddog.net.model import load_model
    p = _variants(tmp_path, _save_state(tmp_path / "ok.safetensors", tiny_net), ".safetensors")[kind]
    with pytest.raises(InputError) as e:
        load_model(p)
    assert needle in str(e.value) and str(p) in str(e.value)


# ---------------------------------------------------------------- BVH

def _bvh(**change):
    text = open(SAMPLE_BVH).read()
    head, motion = text.split("MOTION", 1)
    lines = motion.strip().splitlines()
    rows = change.get("rows", lines[2:])
    frames = change.get("frames", len(rows))
    return head + f"MOTION\nFrames: {frames}\nFrame Time: {change.get('ft', 0.1)}\n" + "\n".join(rows) + "\n"


def _row0(value):
    text = open(SAMPLE_BVH).read()
    rows = text.split("MOTION", 1)[1].strip().splitlines()[2:]
    first = rows[0].split()
    first[4] = value
    return [" ".join(first)] + rows[1:]


@pytest.mark.parametrize("text,needle", [
    (_bvh(rows=_row0("nan")), "NaN, inf"),
    (_bvh(rows=_row0("-inf")), "NaN, inf"),
    (_bvh(rows=_row0("1e300")), "NaN, inf"),
    (_bvh().replace("CHANNELS 3 Zrotation Xrotation Yrotation", "CHANNELS 2 Zrotation Xrotation", 1), "MOTION has"),
    (_bvh().replace("CHANNELS 3 Zrotation Xrotation Yrotation", "CHANNELS 4 Zrotation Xrotation Yrotation", 1),
     "'CHANNELS 4'"),
    (_bvh()[:-700], "truncated"),
    (_bvh(frames=0, rows=[]), "at least 1 frame"),
    (_bvh(ft=0), "Frame Time"),
    (_bvh(ft="nan"), "Frame Time"),
    (_bvh(ft="1e300"), "Frame Time"),
    (_bvh(ft=-0.03), "Frame Time"),
    (_bvh().replace("OFFSET 0.00000000 -0.06684356", "OFFSET inf -0.06684356", 1), "bad OFFSET"),
    (_bvh().replace("JOINT lArm", "JOINT lForearm", 1), "twice"),
])
def test_bvh_bad_contents(tmp_path, text, needle):
    from rgbddog.io.bvh import BvhError, read_bvh
    (tmp_path / "m.bvh").write_text(text)
    with pytest.raises(BvhError) as e:
        read_bvh(tmp_path / "m.bvh")
    assert needle in str(e.value) and str(tmp_path / "m.bvh") in str(e.value)


def test_bvh_nan_through_the_cli_never_reaches_svd(tmp_path, capsys):
    """NaN channels used to end in numpy's 'SVD did not converge' traceback in motion view."""
    (tmp_path / "m.bvh").write_text(_bvh(rows=_row0("nan")))
    code, err = run(["motion", "view", str(tmp_path / "m.bvh"), "--out", str(tmp_path / "m.gif")], capsys)
    one_line_error(code, err, str(tmp_path / "m.bvh"), "NaN")
    assert "SVD" not in err and not (tmp_path / "m.gif").exists()
    (tmp_path / "t.bvh").write_text(_bvh(ft="1e-30"))
    code, err = run(["prior", "train", "--motions", str(tmp_path / "t.bvh"), "--out", str(tmp_path / "p.npz")], capsys)
    one_line_error(code, err, "Frame Time")
    assert not (tmp_path / "p.npz").exists()


# ---------------------------------------------------------------- motion capture (motion import)

def _capture(values):
    return "\n".join(",".join(f"{v:.5f}" for v in row) for row in values.reshape(len(values), -1)) + "\n"


@pytest.mark.parametrize("values,needle", [
    (np.zeros((10, 27, 3)), "joints coincide"),
    (np.full((10, 27, 3), 0.7), "joints coincide"),
    (np.random.default_rng(0).normal(size=(10, 27, 3)) * 100, "must be metres"),
])
def test_capture_degenerate(tmp_path, capsys, values, needle):
    (tmp_path / "c.txt").write_text(_capture(values))
    code, err = run(["motion", "import", str(tmp_path / "c.txt"), "--out", str(tmp_path / "c.bvh")], capsys)
    one_line_error(code, err, needle, str(tmp_path / "c.txt"))
    assert not (tmp_path / "c.bvh").exists()


@pytest.mark.parametrize("content,needle", [
    ("\n".join(",".join(["0.1"] * 84) for _ in range(3)), "84 values, expected 81"),
    ("\n".join(",".join(["nan"] * 81) for _ in range(3)), "NaN"),
])
def test_capture_columns_and_nan(tmp_path, capsys, content, needle):
    (tmp_path / "c.txt").write_text(content)
    code, err = run(["motion", "import", str(tmp_path / "c.txt"), "--out", str(tmp_path / "c.bvh")], capsys)
    one_line_error(code, err, needle)


# ---------------------------------------------------------------- dog spec JSON

@pytest.mark.parametrize("content,needle", [
    ('{"withers_height": NaN}', "finite number"),
    ('{"withers_height": Infinity}', "finite number"),
    ('{"bulk": "1.0"}', "finite number"),
    ('{"ear_erect": true}', "finite number"),
    ('{"name": 5}', "'name'"),
    ('{"tail_lenght": 0.5}', "unknown dog parameter"),
    ('{"coefficients": [NaN, 1]}', "finite numbers"),
    ('{"shape": "beagle", "extra": 1}', "unknown key"),
    ("", "is empty"),
    ("[" * 100000, "not valid JSON"),
])
def test_dog_spec_json(tmp_path, capsys, content, needle):
    (tmp_path / "d.json").write_text(content)
    code, err = run(["motion", "generate", "sit", "--dog", str(tmp_path / "d.json"), "--out", str(tmp_path / "m.bvh")],
                    capsys)
    one_line_error(code, err, needle, str(tmp_path / "d.json"))
    assert not (tmp_path / "m.bvh").exists()


def test_dog_spec_folder(tmp_path, capsys):
    (tmp_path / "d.json").mkdir()
    code, err = run(["dog", "export", str(tmp_path / "d.json"), "--out", str(tmp_path / "out")], capsys)
    one_line_error(code, err, "is a folder")


# ---------------------------------------------------------------- CSVs of a prediction

def test_binary_joints_csv(tmp_path, capsys):
    (tmp_path / "gt.csv").write_bytes(bytes(range(128, 256)))
    from rgbddog.io.joints_csv import read_gt
    with pytest.raises(InputError, match="not a text file"):
        read_gt(tmp_path / "gt.csv")


# ---------------------------------------------------------------- main(): what is not an input error

def _boom(*a, **k):
    raise RuntimeError("boom\nsecond line")


def test_an_unexpected_exception_is_one_line_and_exit_1(tmp_path, capsys, monkeypatch):
    import rgbddog.body.params as params
    monkeypatch.setattr(params, "random_params", _boom)
    code, err = run(["dog", "random", "--seed", "1", "--out", str(tmp_path / "p.json")], capsys)
    assert code == 1 and len(err.strip().splitlines()) == 1, err
    assert err.startswith("error: internal error (RuntimeError: boom second line); please report it with the "
                          "command; RGBDDOG_DEBUG=1 shows the traceback")
    monkeypatch.setenv("RGBDDOG_DEBUG", "1")
    with pytest.raises(RuntimeError, match="boom"):
        main(["dog", "random", "--seed", "1", "--out", str(tmp_path / "p.json")])


def test_eof_is_not_an_abort_but_ctrl_c_is(tmp_path, capsys, monkeypatch):
    import rgbddog.body.params as params

    def eof(*a, **k):
        raise EOFError("No data left in file")
    monkeypatch.setattr(params, "random_params", eof)
    code, err = run(["dog", "random", "--seed", "1", "--out", str(tmp_path / "p.json")], capsys)
    assert code == 1 and "internal error (EOFError" in err, err

    def interrupt(*a, **k):
        raise KeyboardInterrupt
    monkeypatch.setattr(params, "random_params", interrupt)
    code, err = run(["dog", "random", "--seed", "1", "--out", str(tmp_path / "p.json")], capsys)
    assert code == 130 and err.strip().splitlines()[-1] == "aborted"


def test_click_usage_errors_stay_clicks(tmp_path, capsys):
    code, err = run(["dog", "random", "--seed", "x", "--out", str(tmp_path / "p.json")], capsys)
    assert code == 2 and "Invalid value for '--seed'" in err and "Usage:" in err
