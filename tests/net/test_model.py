import torch

from rgbddog.net.config import HourglassConfig
from rgbddog.net.model import StackedHourglass, stacked_mse


def test_paper_configuration_shapes():
    cfg = HourglassConfig()
    net = StackedHourglass(cfg).eval()
    with torch.no_grad():
        out = net(torch.zeros(1, 1, 256, 256))
    assert len(out) == 2 and out[-1].shape == (1, 129, 64, 64)
    n_params = sum(p.numel() for p in net.parameters())
    assert 5e6 < n_params < 1e7          # a 2-stack, 256-feature hourglass is ~6.7M parameters


def test_small_configuration_trains_one_step():
    cfg = HourglassConfig.cpu_small()
    net = StackedHourglass(cfg)
    x = torch.randn(2, cfg.in_channels, cfg.input_size, cfg.input_size)
    target = torch.rand(2, 129, cfg.heatmap_size, cfg.heatmap_size)
    opt = torch.optim.RMSprop(net.parameters(), lr=2.5e-3)
    loss0 = stacked_mse(net(x), target)
    loss0.backward()
    opt.step()
    assert torch.isfinite(loss0) and net(x)[-1].shape == (2, 129, 32, 32)


def test_save_and_load_round_trip(tmp_path):
    import pytest
    from rgbddog.errors import InputError
    from rgbddog.net.model import load_model, save_model
    net = StackedHourglass(HourglassConfig.cpu_small()).eval()
    save_model(net, tmp_path / "m.safetensors", {"note": "test"})
    back = load_model(tmp_path / "m.safetensors")
    assert back.cfg == net.cfg and all(torch.equal(a, b) for a, b in zip(net.state_dict().values(),
                                                                          back.state_dict().values()))
    with pytest.raises(InputError, match="not found"):
        load_model(tmp_path / "missing.safetensors")


def test_coordinate_loss_is_zero_on_exact_maps_and_has_gradients():
    import numpy as np

    from rgbddog.data.targets import heatmaps
    from rgbddog.net.decode import decode_soft
    from rgbddog.net.model import stacked_coord_l1

    rng = np.random.default_rng(0)
    joints_in = rng.uniform(20, 108, (2, 43, 3)).astype(np.float32)
    maps = heatmaps(joints_in, 128, 32, mirror_peak=0.0)
    exact = torch.from_numpy(maps).requires_grad_(True)
    # a Gaussian drawn at sub-pixel positions: the local centroid reads them back to ~0.1 map pixel
    assert stacked_coord_l1([exact], torch.from_numpy(joints_in), 128).item() < 0.25
    shifted = torch.from_numpy(heatmaps(joints_in + 6.0, 128, 32, mirror_peak=0.0)).requires_grad_(True)
    loss = stacked_coord_l1([shifted], torch.from_numpy(joints_in), 128)
    assert loss.item() > 2.0
    loss.backward()
    assert shifted.grad.abs().sum() > 0
    # the loss reads what decode_soft reads
    j_dec, _ = decode_soft(maps, 128, pair_px=0.0)
    assert np.abs(j_dec - joints_in).mean() < 0.5


def test_leg_side_check_restores_exchanged_legs():
    import numpy as np

    from rgbddog.body.dog import make_dog
    from rgbddog.body.params import preset
    from rgbddog.body.skeleton import LEG_CHAINS
    from rgbddog.net.decode import leg_side_order

    dog = make_dog(preset("beagle"))
    turn = np.array([[1.0, 0, 0], [0, -1, 0], [0, 0, -1]])        # dog's y-up frame -> camera (y down)
    truth = (dog.neutral_joints @ turn.T + [0.0, 0.0, 3.0])[None].repeat(2, 0)
    swapped = truth.copy()
    (lf, rf), _ = LEG_CHAINS
    swapped[1, lf + rf] = truth[1, rf + lf]                       # frame 1: front legs exchanged
    order = leg_side_order(swapped)
    assert (order[0] == np.arange(43)).all()                      # the right way round: untouched
    fixed = np.take_along_axis(swapped, order[..., None], 1)
    assert np.allclose(fixed, truth)
    assert (leg_side_order(truth) == np.arange(43)).all()


def test_widened_model_computes_the_same_maps():
    from dataclasses import replace
    from rgbddog.net.model import widen_state
    torch.manual_seed(0)
    small = StackedHourglass(HourglassConfig.cpu_small())
    x = torch.randn(3, 2, 128, 128)
    small(x)                                            # give batch norm non-trivial running statistics
    wide = StackedHourglass(replace(small.cfg, features=96))
    wide.load_state_dict(widen_state(small.state_dict(), wide))
    for mode in ("train", "eval"):
        small.train(mode == "train"), wide.train(mode == "train")
        with torch.no_grad():
            for a, b in zip(small(x), wide(x)):
                assert torch.allclose(a, b, atol=1e-5), mode
    # and the new channels can learn: the zero weights from them into the maps get gradients
    wide(x)[-1].square().mean().backward()
    assert wide.heads[-1].weight.grad[:, small.cfg.features:].abs().sum() > 0
