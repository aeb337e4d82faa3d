import os
from dataclasses import MISSING, fields

import pytest
import torch

from rgbddog.cli import cli, main
from rgbddog.data.dataset import DatasetConfig, generate_dataset
from rgbddog.errors import InputError
from rgbddog.net.config import TrainConfig
from rgbddog.net.model import load_model
from rgbddog.net.train import augment, train


@pytest.fixture(scope="module")
def tiny_data(tmp_path_factory):
    out = tmp_path_factory.mktemp("ds")
    cfg = DatasetConfig(dogs=("beagle",), actions=("walk", "sit"), seconds=0.5, frame_step=10, cameras=3,
                        mirror=False, noise="kinect_v2", crop_size=128).validate()
    generate_dataset(cfg, out, list(range(len(cfg.units()))))
    return out


def test_resumed_training_equals_one_run(tiny_data, tmp_path):
    base = dict(data=str(tiny_data), steps=6, batch_size=4, eval_every=3, val_every_kth_shard=2, val_samples=8,
                warmup_steps=2)
    train(TrainConfig(out=str(tmp_path / "a"), **base), log=lambda s: None)
    train(TrainConfig(out=str(tmp_path / "b"), **(base | {"stop_at_step": 4})), log=lambda s: None)
    train(TrainConfig(out=str(tmp_path / "b"), **base), log=lambda s: None)          # resumes at step 4
    a, b = (load_model(tmp_path / r / "model.safetensors").state_dict() for r in "ab")
    assert all(torch.allclose(a[k].float(), b[k].float(), atol=1e-5) for k in a)
    assert (tmp_path / "a" / "log.jsonl").read_text().count("PA-MPJPE") == 2
    (tmp_path / "a" / "ckpt.pt").write_bytes(b"corrupt")
    with pytest.raises(InputError, match="corrupt"):
        train(TrainConfig(out=str(tmp_path / "a"), **(base | {"steps": 8})), log=lambda s: None)
    with pytest.raises(InputError, match="corrupt"):
        load_model(tmp_path / "a" / "ckpt.pt")


def test_augmentation_keeps_joints_on_the_image():
    # a single bright pixel at a joint must move with the joint (scale, shift and mirror)
    S, B = 128, 16
    x = torch.zeros(B, 2, S, S)
    j = torch.full((B, 43, 3), 64.0)
    j[:, 3, :2] = torch.tensor([40.0, 50.0])
    x[:, :, 50, 40] = 1.0
    xa, ja = augment(x, j, torch.Generator().manual_seed(0))
    partners = []
    for b in range(B):
        lit = torch.nonzero(xa[b, 1] > 0)
        if len(lit) == 0:                              # occluded by the random square or a dropped pixel
            continue
        r, c = lit.float().mean(0)
        # the lit pixel is joint 3 or (mirrored) its partner 9
        d = {k: float(torch.dist(torch.stack([c, r]), ja[b, k, :2])) for k in (3, 9)}
        k = min(d, key=d.get)
        assert d[k] < 1.5, (b, d)
        partners.append(k)
    # most samples keep the pixel, and both the plain and the mirrored case were checked
    assert len(partners) >= B * 3 // 4 and set(partners) == {3, 9}, partners


def test_ddp_two_processes_on_cpu(tiny_data, tmp_path):
    """torchrun with two CPU processes (gloo): the DDP path trains and rank 0 writes the model."""
    import subprocess
    import sys
    out = tmp_path / "ddp"
    cmd = [sys.executable, "-m", "torch.distributed.run", "--standalone", "--nproc_per_node", "2",
           "-m", "rgbddog", "train", "--data", str(tiny_data), "--out", str(out), "--steps", "4",
           "--batch-size", "2", "--eval-every", "4", "--val-every-kth-shard", "2", "--val-samples", "4",
           "--threads", "1", "--device", "cpu"]
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr[:3000] + " ... " + r.stderr[-2000:]
    assert load_model(out / "model.safetensors") is not None and "val @ 4" in r.stderr


def test_fine_tuning_with_the_coordinate_loss_and_the_depth_flip(tiny_data, tmp_path):
    base = dict(data=str(tiny_data), steps=2, batch_size=4, eval_every=2, val_every_kth_shard=2, val_samples=8,
                warmup_steps=1)
    first = train(TrainConfig(out=str(tmp_path / "a"), **base), log=lambda s: None)
    msgs = []
    train(TrainConfig(out=str(tmp_path / "b"), init_from=str(first), coord_weight=1e-3, depth_flip=0.5, **base),
          log=msgs.append)
    assert any("starting from the weights" in m for m in msgs)
    # a wider model of the same layout starts from the narrow one's weights (model.widen_state) ...
    msgs = []
    wide = train(TrainConfig(out=str(tmp_path / "c"), init_from=str(first), model="cpu_medium", **base), log=msgs.append)
    assert any("widened 64 -> 128" in m for m in msgs) and load_model(wide).cfg.features == 128
    # ... but not a narrower one
    with pytest.raises(InputError, match="different model config"):
        train(TrainConfig(out=str(tmp_path / "d"), init_from=str(wide), model="cpu_small", **base), log=lambda s: None)


def test_every_train_config_field_is_a_cli_option_with_the_same_default():
    options = {p.name: p for p in cli.commands["train"].params}
    assert list(options) == [f.name for f in fields(TrainConfig)]       # no other option, in field order
    for f in fields(TrainConfig):
        option = options[f.name]
        assert option.opts == ["--" + f.name.replace("_", "-")] and option.help == f.metadata["help"]
        assert option.required == (f.default is MISSING)
        if f.default is not MISSING:
            assert option.default == f.default and option.show_default, f.name
    # what the command passes on, given only the required options, is the dataclass's defaults
    ctx = cli.commands["train"].make_context("train", ["--data", "d", "--out", "o"])
    assert TrainConfig(**ctx.params) == TrainConfig(data="d", out="o")
    ctx = cli.commands["train"].make_context("train", ["--data", "d", "--out", "o", "--no-augment", "--lr", "2e-4"])
    assert TrainConfig(**ctx.params) == TrainConfig(data="d", out="o", augment=False, lr=2e-4)


@pytest.mark.parametrize("bad", [
    {"data": "no/such/dataset"}, {"model": "huge"}, {"steps": 0}, {"batch_size": 0}, {"lr": 0.0},
    {"lr": float("nan")}, {"optimizer": "sgd"}, {"warmup_steps": -1}, {"eval_every": 0},
    {"val_every_kth_shard": 1}, {"val_samples": 0}, {"ckpt_minutes": -1.0}, {"ckpt_steps": -1}, {"minutes": -1.0},
    {"stop_at_step": -1}, {"coord_weight": -0.1}, {"init_from": "no/such/model.safetensors"}, {"seed": -1},
    {"device": "gpu"}, {"threads": -2}])
def test_train_config_rejects_bad_values(bad, tmp_path):
    cfg = TrainConfig(**({"data": str(tmp_path), "out": str(tmp_path / "run")} | bad))
    option = "--" + next(iter(bad)).replace("_", "-")
    with pytest.raises(InputError, match=option) as e:
        cfg.validate()
    assert "\n" not in str(e.value)
    with pytest.raises(InputError, match=option):
        train(cfg, log=lambda s: None)
    assert not (tmp_path / "run").exists()


def test_train_config_validate_returns_itself(tmp_path):
    cfg = TrainConfig(data=str(tmp_path), out=str(tmp_path / "run"), optimizer="rmsprop", device="cuda:1")
    assert cfg.validate() is cfg


@pytest.mark.parametrize("args, option", [(["--steps", "0"], "--steps"), (["--optimizer", "sgd"], "--optimizer"),
                                          (["--val-every-kth-shard", "1"], "--val-every-kth-shard")])
def test_train_cli_bad_value_exits_2_with_one_line(args, option, tmp_path, capsys):
    out = tmp_path / "run"
    with pytest.raises(SystemExit) as e:
        main(["train", "--data", str(tmp_path), "--out", str(out), *args])
    assert e.value.code == 2
    err = capsys.readouterr().err
    assert err.startswith("error: " + option) and err.count("\n") == 1, err
    assert not out.exists()


def test_train_cli_value_of_the_wrong_type_exits_2(tmp_path, capsys):
    with pytest.raises(SystemExit) as e:
        main(["train", "--data", str(tmp_path), "--out", str(tmp_path / "run"), "--batch-size", "many"])
    assert e.value.code == 2 and "'--batch-size': 'many' is not a valid integer" in capsys.readouterr().err
    assert not (tmp_path / "run").exists()


# ---------------------------------------------------------------- faults (issue 18)

BASE = dict(steps=2, batch_size=4, eval_every=2, val_every_kth_shard=2, val_samples=8, warmup_steps=1)


def test_a_dataset_of_one_shard_is_a_one_line_error(tmp_path):
    data = tmp_path / "ds"
    cfg = DatasetConfig(dogs=("beagle",), actions=("walk",), seconds=0.5, frame_step=10, cameras=2, mirror=False,
                        noise="none", crop_size=128).validate()
    generate_dataset(cfg, data, [0])
    with pytest.raises(InputError, match="has 1 shard .*used for validation: generate at least 2") as e:
        train(TrainConfig(data=str(data), out=str(tmp_path / "run"), **BASE), log=lambda s: None)
    assert "\n" not in str(e.value)
    assert not (tmp_path / "run").exists()            # nothing written, no lock left


def test_a_second_run_into_the_same_folder_is_refused_and_a_stale_lock_taken_over(tiny_data, tmp_path):
    import socket
    import subprocess
    import sys
    out = tmp_path / "run"
    out.mkdir()
    other = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    try:
        (out / "train.lock").write_text(f"{other.pid} {socket.gethostname()}")
        with pytest.raises(InputError, match=f"another training run \\(pid {other.pid}\\) is writing"):
            train(TrainConfig(data=str(tiny_data), out=str(out), **BASE), log=lambda s: None)
        assert (out / "train.lock").read_text().startswith(str(other.pid))       # not ours to remove
        (out / "train.lock").write_text(f"{other.pid} node-17.cluster")
        with pytest.raises(InputError, match="node-17.cluster .*remove the lock"):
            train(TrainConfig(data=str(tiny_data), out=str(out), **BASE), log=lambda s: None)
    finally:
        other.kill()
        other.wait()
    (out / "train.lock").write_text(f"{other.pid} {socket.gethostname()}")       # its run was killed
    seen = []
    train(TrainConfig(data=str(tiny_data), out=str(out), **BASE),
          log=lambda s: seen.append((out / "train.lock").read_text()))
    assert seen and all(s.startswith(str(os.getpid())) for s in seen)          # held while training
    assert not (out / "train.lock").exists() and (out / "model.safetensors").is_file()


def test_a_checkpoint_of_another_model_names_the_model_to_use(tiny_data, tmp_path):
    out = tmp_path / "run"
    train(TrainConfig(data=str(tiny_data), out=str(out), **BASE), log=lambda s: None)            # cpu_small
    with pytest.raises(InputError) as e:
        train(TrainConfig(data=str(tiny_data), out=str(out), model="cpu_medium", **(BASE | {"steps": 4})),
              log=lambda s: None)
    msg = str(e.value)
    assert "made with model cpu_small, not cpu_medium: use --model cpu_small to resume, or a new --out" in msg, msg
    assert "corrupt" not in msg and "\n" not in msg


def test_checkpoints_every_n_steps(tiny_data, tmp_path):
    out = tmp_path / "run"
    steps_in_ckpt = []

    def log(line):
        if line.startswith("  val @ 3"):
            steps_in_ckpt.append(torch.load(out / "ckpt.pt", weights_only=True)["step"])
    train(TrainConfig(data=str(tiny_data), out=str(out), ckpt_steps=2, **(BASE | {"steps": 3, "eval_every": 3})),
          log=log)
    assert steps_in_ckpt == [2]          # written at step 2, long before --ckpt-minutes
