"""The depth_only input (HourglassConfig.input): every reading of the crop in, the mask only placing the
crop and the reference depth."""
from dataclasses import asdict

import numpy as np
import pytest
import torch

from rgbddog.data.dataset import DatasetConfig, generate_dataset, load_split
from rgbddog.errors import InputError
from rgbddog.net.config import HourglassConfig, TrainConfig
from rgbddog.net.infer import prepare_frame
from rgbddog.net.model import StackedHourglass, load_model
from rgbddog.net.train import depth_only_augment, prepare, segmenter_box, train


@pytest.fixture(scope="module")
def unmasked_data(tmp_path_factory):
    out = tmp_path_factory.mktemp("ds_full")
    cfg = DatasetConfig(dogs=("beagle",), actions=("walk", "sit"), seconds=0.5, frame_step=10, cameras=3,
                        mirror=False, noise="kinect_v2", crop_size=128, keep_unmasked=True).validate()
    generate_dataset(cfg, out, list(range(len(cfg.units()))))
    return out


def test_the_named_config_and_files_written_before_the_field():
    depth = HourglassConfig.named("cpu_medium_depth")
    assert depth.input == "depth_only" and depth.in_channels == 2
    old = asdict(HourglassConfig.named("cpu_medium"))
    del old["input"]                                   # a file written before `input` existed
    assert HourglassConfig.name_of(old) == "cpu_medium"
    assert HourglassConfig.name_of({"no_such_field": 1}) is None


def test_prepare_takes_every_reading_and_the_masked_reference(unmasked_data):
    arrays = load_split(unmasked_data, "train", unmasked=True)
    masked = prepare(arrays, HourglassConfig.named("cpu_medium"))
    full = prepare(arrays, HourglassConfig.named("cpu_medium_depth"))
    assert np.array_equal(masked.ref_depth, full.ref_depth) and np.array_equal(masked.joints_in, full.joints_in)
    dog = masked.inputs[:, 1] > 0
    assert np.array_equal(full.inputs[:, 0][dog], masked.inputs[:, 0][dog])     # the dog's readings as before
    assert np.array_equal(full.inputs[:, 1] > 0, arrays["depth_full"] > 0)     # every reading counts
    assert (full.inputs[:, 1] > 0).sum() > 1.5 * dog.sum()                     # the floor round the dog
    with pytest.raises(InputError, match="keep_unmasked"):
        prepare(load_split(unmasked_data, "train"), HourglassConfig.named("cpu_medium_depth"))


def test_a_dataset_without_the_unmasked_crops_is_a_one_line_error(tmp_path):
    cfg = DatasetConfig(dogs=("beagle",), actions=("walk",), seconds=0.5, frame_step=10, cameras=1,
                        mirror=False, noise="none", crop_size=64).validate()
    generate_dataset(cfg, tmp_path, [0])
    with pytest.raises(InputError, match='"keep_unmasked": true'):
        load_split(tmp_path, unmasked=True)


def _inputs(S):
    x = torch.zeros(6, 2, S, S)
    x[:, 0, 20:60, 30:90] = torch.rand(6, 40, 60) * 0.6 - 0.3          # the dog, within the coded range
    x[:, 0, 100:128] = torch.linspace(0.2, 0.6, 28)[:, None]           # floor below it
    x[:, 0, 0:4] = 1.0                                                 # far away, clipped
    x[:, 1] = (x[:, 0] != 0).float()
    dog = torch.zeros(6, S, S, dtype=torch.bool)
    dog[:, 20:60, 30:90] = True
    return x, dog


def test_the_reference_moves_the_depth_channel_and_the_joints_together(monkeypatch):
    import rgbddog.net.train as train_module
    monkeypatch.setattr(train_module, "WALL_P", 0.0)
    mcfg = HourglassConfig.named("cpu_medium_depth")
    S = mcfg.input_size
    gen = torch.Generator().manual_seed(0)
    x, dog = _inputs(S)
    j = torch.rand(6, 43, 3) * (S - 1)
    same_x, same_j = depth_only_augment(x, j, dog, gen, 0.0, mcfg)
    assert torch.equal(same_x, x) and torch.equal(same_j, j)
    xj, jj = depth_only_augment(x, j, dog, gen, 1.0, mcfg)
    dx = (xj[:, 0, 20:60, 30:90] - x[:, 0, 20:60, 30:90]).flatten(1)
    dz = (jj[..., 2] - j[..., 2])
    assert torch.allclose(dx, dx[:, :1].expand_as(dx), atol=1e-6) and (dx[:, 0].abs() > 0).all()
    assert torch.allclose(dx[:, 0] * (S - 1) / 2, dz[:, 0], atol=1e-4)      # a joint keeps its depth in the input
    assert torch.equal(xj[:, 0, 0:4], x[:, 0, 0:4]) and torch.equal(xj[:, 1], x[:, 1])
    assert torch.equal(jj[..., :2], j[..., :2])


def test_walls_stand_behind_the_dog(monkeypatch):
    import rgbddog.net.train as train_module
    monkeypatch.setattr(train_module, "WALL_P", 1.0)
    monkeypatch.setattr(train_module, "REF_JITTER_M", 0.0)
    mcfg = HourglassConfig.named("cpu_medium_depth")
    S = mcfg.input_size
    x, dog = _inputs(S)
    j = torch.rand(6, 43, 3) * (S - 1)
    xw, jw = depth_only_augment(x, j, dog, torch.Generator().manual_seed(1), 1.0, mcfg)
    assert torch.equal(xw[:, :, 20:60, 30:90], x[:, :, 20:60, 30:90]) and torch.equal(jw, j)   # the dog untouched
    new = (xw[:, 0] != x[:, 0]) | (xw[:, 1] != x[:, 1])
    far = x[:, 0, 20:60, 30:90].flatten(1).max(1).values
    clear = train_module.WALL_CLEAR / (mcfg.offset_range_mm / 1000) - 1e-6
    assert new.flatten(1).any(1).all()                                 # every sample got its wall ...
    assert (xw[:, 1] == 1).all()                                       # ... and every pixel a reading (+1: far)
    assert (xw[:, 0][new] >= (far[:, None, None].expand_as(new))[new] + clear).all()
    assert (xw[:, 1][new] == 1).all() and (xw[:, 0] <= x[:, 0] + 1e-6)[x[:, 1] > 0].all()   # only ever nearer


def _cropped_dog(S, tail_read=True):
    """A dog's full-image mask cropped as the shards crop it (Algorithm 1 from the whole silhouette), and its
    readings in the crop: a body and a thin tail to the right, the tail read or not."""
    from rgbddog.data.targets import crop_image, crop_transform
    mask = np.zeros((424, 512), bool)
    mask[200:240, 200:290] = True                                      # body
    mask[205:208, 290:320] = True                                      # tail
    depth = np.where(mask, 2.0, 0.0)
    if not tail_read:
        depth[205:208, 290:320] = 0.0                                  # seen edge-on: no readings
    tf = crop_transform(mask, S)
    dog = torch.from_numpy(crop_image(mask.astype(float), mask, tf) > 0)[None]
    read = torch.from_numpy(crop_image(depth, mask, tf) > 0)[None]
    x = torch.zeros(1, 2, S, S)
    x[:, 0] = torch.where(read, torch.linspace(-0.5, 0.5, S)[None, None, :].expand(1, S, S), torch.zeros(1, S, S))
    x[:, 1] = read.float()
    return x, dog, tf


def test_segmenter_box_leaves_a_fully_read_dog_where_it_was(monkeypatch):
    import rgbddog.net.train as train_module
    monkeypatch.setattr(train_module, "BOX_P", 1.0)
    monkeypatch.setattr(train_module, "BOX_SHRINK_PX", 0.0)
    S = 128
    x, dog, tf = _cropped_dog(S)
    j = torch.rand(1, 43, 3) * (S - 1)
    same_x, same_j = segmenter_box(x, j, dog, torch.tensor([tf.a]), torch.Generator().manual_seed(0), 0.0)
    assert torch.equal(same_x, x) and torch.equal(same_j, j)           # p = 0: nothing moves
    x2, j2 = segmenter_box(x, j, dog, torch.tensor([tf.a]), torch.Generator().manual_seed(0), 1.0)
    assert (j2[..., :2] - j[..., :2]).abs().max() < 1.5                 # the same box: within a crop pixel or so
    assert torch.equal(j2[..., 2], j[..., 2])


def test_segmenter_box_crops_to_the_readings_and_moves_the_joints_with_them(monkeypatch):
    import rgbddog.net.train as train_module
    from rgbddog.data.targets import crop_transform
    monkeypatch.setattr(train_module, "BOX_P", 1.0)
    monkeypatch.setattr(train_module, "BOX_SHRINK_PX", 0.0)
    S = 128
    x, dog, tf = _cropped_dog(S, tail_read=False)
    read = x[0, 1] > 0
    ys, xs = torch.nonzero(read, as_tuple=True)
    j = torch.zeros(1, 43, 3)
    j[0, :, 0] = xs[::max(1, len(xs) // 43)][:43].float()              # joints on reading pixels
    j[0, :, 1] = ys[::max(1, len(ys) // 43)][:43].float()
    x2, j2 = segmenter_box(x, j, dog, torch.tensor([tf.a]), torch.Generator().manual_seed(0), 1.0)
    # the readings now fill the box Algorithm 1 gives a mask of just them (the body, without the tail)
    body = np.zeros((424, 512), bool)
    body[200:240, 200:290] = True
    want = crop_transform(body, S)
    ys2, xs2 = torch.nonzero(x2[0, 1] > 0, as_tuple=True)
    got_w = float(xs2.max() - xs2.min() + 1)
    assert abs(got_w - want.a * 90) < 2.5 and got_w > (xs.max() - xs.min() + 1) + 5   # zoomed in
    # each joint still lies on the reading it lay on (nearest resampling: the same value)
    u, v = j2[0, :, 0].round().long(), j2[0, :, 1].round().long()
    before = x[0, 0, j[0, :, 1].long(), j[0, :, 0].long()]
    assert torch.allclose(x2[0, 0, v, u], before, atol=2 / S)


def test_prepare_frame_keeps_the_floor_for_a_depth_only_model():
    depth = np.full((424, 512), 3.0)                                   # the floor and a wall: readings everywhere
    depth[200:240, 230:290] = 2.0                                      # the dog
    mask = np.zeros(depth.shape, bool)
    mask[200:240, 230:290] = True
    masked = StackedHourglass(HourglassConfig.named("cpu_small"))
    full = StackedHourglass(HourglassConfig(**(asdict(masked.cfg) | {"input": "depth_only"})))
    xm, tf_m, ref_m = prepare_frame(depth, mask, masked)
    xf, tf_f, ref_f = prepare_frame(depth, mask, full)
    assert tf_m == tf_f and ref_m == ref_f == 2.0                      # the mask placed the crop and the reference
    assert (xm[1] > 0).mean() < 0.9 and (xf[1] > 0).all()
    assert np.array_equal(xf[0][xm[1] > 0], xm[0][xm[1] > 0])
    assert np.allclose(xf[0][xm[1] == 0], 1.0)                         # 1 m behind the dog: the coding's edge


def _from_a_masked_run(unmasked_data, tmp_path, model: str, mask_augment: float):
    """Two tiny runs: cpu_medium for 2 steps (RUN a), then `model` from its weights (RUN b) ->
    (b's weights, b's log lines, the runs' shared options)."""
    base = dict(data=str(unmasked_data), steps=2, batch_size=4, eval_every=2, val_every_kth_shard=2,
                val_samples=8, warmup_steps=1)
    first = train(TrainConfig(out=str(tmp_path / "a"), model="cpu_medium", **base), log=lambda s: None)
    msgs = []
    out = train(TrainConfig(out=str(tmp_path / "b"), model=model, init_from=str(first),
                            mask_augment=mask_augment, **base), log=msgs.append)
    return out, msgs, base


def test_a_depth_only_model_trains_from_a_masked_models_weights(unmasked_data, tmp_path):
    out, msgs, base = _from_a_masked_run(unmasked_data, tmp_path, "cpu_medium_depth", 0.5)
    assert any("starting from the weights" in m and "widened" not in m for m in msgs)
    assert load_model(out).cfg == HourglassConfig.named("cpu_medium_depth")
    # its checkpoint resumes as cpu_medium_depth and is refused as cpu_medium, naming the model
    with pytest.raises(InputError, match="use --model cpu_medium_depth to resume"):
        train(TrainConfig(out=str(tmp_path / "b"), model="cpu_medium", **(base | {"steps": 3})), log=lambda s: None)


# ---------------------------------------------------------------- masked_and_full: both pairs

def test_masked_and_full_holds_the_masked_pair_then_every_reading(unmasked_data):
    arrays = load_split(unmasked_data, "train", unmasked=True)
    both_cfg = HourglassConfig.named("cpu_medium_both")
    assert both_cfg.in_channels == 4 and both_cfg.sees_unmasked
    masked = prepare(arrays, HourglassConfig.named("cpu_medium"))
    full = prepare(arrays, HourglassConfig.named("cpu_medium_depth"))
    both = prepare(arrays, both_cfg)
    assert np.array_equal(both.inputs[:, :2], masked.inputs) and np.array_equal(both.inputs[:, 2:], full.inputs)
    assert np.array_equal(both.joints_in, masked.joints_in)
    depth = np.full((424, 512), 3.0)
    depth[200:240, 230:290] = 2.0
    mask = np.zeros(depth.shape, bool)
    mask[200:240, 230:290] = True
    small = HourglassConfig.named("cpu_small")
    xb, _, _ = prepare_frame(depth, mask, StackedHourglass(HourglassConfig(**(asdict(small) | {"input": "masked_and_full"}))))
    xm, _, _ = prepare_frame(depth, mask, StackedHourglass(small))
    xf, _, _ = prepare_frame(depth, mask, StackedHourglass(HourglassConfig(**(asdict(small) | {"input": "depth_only"}))))
    assert np.array_equal(xb, np.concatenate([xm, xf]))


def test_masked_and_full_starts_as_the_masked_model_and_trains_with_degraded_masks(unmasked_data, tmp_path):
    from rgbddog.net.model import widen_state
    small = HourglassConfig.named("cpu_small")
    masked = StackedHourglass(small).eval()
    both = StackedHourglass(HourglassConfig(**(asdict(small) | {"input": "masked_and_full"}))).eval()
    both.load_state_dict(widen_state(masked.state_dict(), both))
    x = torch.rand(2, 4, 128, 128)
    with torch.no_grad():
        assert torch.allclose(both(x)[-1], masked(x[:, :2])[-1], atol=1e-5)   # the new pair enters with zero weight
    out, msgs, _ = _from_a_masked_run(unmasked_data, tmp_path, "cpu_medium_both", 1.0)
    assert any("2 -> 4 input channels" in m for m in msgs)
    assert load_model(out).cfg == HourglassConfig.named("cpu_medium_both")


def test_degraded_masks_keep_both_pairs_on_one_reference(unmasked_data):
    from rgbddog.net.train import degrade_masks
    arrays = load_split(unmasked_data, "train", unmasked=True)
    cfg = HourglassConfig.named("cpu_medium_both")
    s = prepare(arrays, cfg)
    idx = np.arange(min(8, len(s.inputs)))
    x = torch.from_numpy(s.inputs[idx])
    j = torch.from_numpy(s.joints_in[idx])
    x2, j2 = degrade_masks(x, j, s.geometry(idx), torch.Generator().manual_seed(3), 1.0, cfg,
                           chances={"erode": 1.0, "paws_on_floor": 1.0})
    moved = (j2[..., 2] - j[..., 2]).abs().amax(1) > 0
    assert moved.any()                                                  # the reference moved on some samples
    kept = (x2[:, 1] > 0) & (x[:, 1] > 0) & (x2[:, 2].abs() < 1) & (x[:, 2].abs() < 1)
    # a dog reading the mask kept has one depth in both pairs, coded from the same (new) reference
    assert torch.allclose(x2[:, 0][kept], x2[:, 2][kept], atol=1e-5)
    assert (x2[:, 1] <= x[:, 1]).all() and torch.equal(x2[:, 3], x[:, 3])   # only the mask lost pixels
