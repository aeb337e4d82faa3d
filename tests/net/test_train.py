import pytest
import torch

from rgbddog.data.dataset import DatasetConfig, generate_dataset
from rgbddog.net.model import load_model
from rgbddog.net.train import TrainConfig, augment, train
from rgbddog.errors import InputError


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
    S = 128
    x = torch.zeros(8, 2, S, S)
    j = torch.full((8, 43, 3), 64.0)
    j[:, 3, :2] = torch.tensor([40.0, 50.0])
    x[:, :, 50, 40] = 1.0
    xa, ja = augment(x, j, torch.Generator().manual_seed(0))
    for b in range(8):
        lit = torch.nonzero(xa[b, 1] > 0)
        if len(lit):                                   # it may be occluded by the random square
            r, c = lit.float().mean(0)
            # the lit pixel is joint 3 or (mirrored) its partner 9
            d = min(float(torch.dist(torch.stack([c, r]), ja[b, k, :2])) for k in (3, 9))
            assert d < 1.5, (b, d)


def test_ddp_two_processes_on_cpu(tiny_data, tmp_path):
    """torchrun with two CPU processes (gloo): the DDP path trains and rank 0 writes the model."""
    import subprocess
    import sys
    out = tmp_path / "ddp"
    cmd = [sys.executable, "-m", "torch.distributed.run", "--standalone", "--nproc_per_node", "2",
           "-m", "rgbddog.net.train", "--data", str(tiny_data), "--out", str(out), "--steps", "4",
           "--batch-size", "2", "--eval-every", "4", "--val-every-kth-shard", "2", "--val-samples", "4",
           "--threads", "1", "--device", "cpu"]
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr[:3000] + " ... " + r.stderr[-2000:]
    assert load_model(out / "model.safetensors") is not None and "val @ 4" in r.stderr


def test_fine_tuning_with_the_coordinate_loss(tiny_data, tmp_path):
    base = dict(data=str(tiny_data), steps=2, batch_size=4, eval_every=2, val_every_kth_shard=2, val_samples=8,
                warmup_steps=1)
    first = train(TrainConfig(out=str(tmp_path / "a"), **base), log=lambda s: None)
    msgs = []
    train(TrainConfig(out=str(tmp_path / "b"), init_from=str(first), coord_weight=1e-3, **base), log=msgs.append)
    assert any("starting from the weights" in m for m in msgs)
    # a wider model of the same layout starts from the narrow one's weights (model.widen_state) ...
    msgs = []
    wide = train(TrainConfig(out=str(tmp_path / "c"), init_from=str(first), model="cpu_medium", **base), log=msgs.append)
    assert any("widened 64 -> 128" in m for m in msgs) and load_model(wide).cfg.features == 128
    # ... but not a narrower one
    with pytest.raises(InputError, match="different model config"):
        train(TrainConfig(out=str(tmp_path / "d"), init_from=str(wide), model="cpu_small", **base), log=lambda s: None)
