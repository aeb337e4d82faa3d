"""Profiles (`predict --profile best|balanced|fast`) set several options at once; options given explicitly win,
on the command line and in the API. `--device auto` picks the GPU when torch sees one, else the CPU."""
import pytest

import rgbddog.pipeline
from rgbddog.cli import main
from rgbddog.errors import InputError
from rgbddog.net.infer import resolve_device
from rgbddog.pipeline.config import PROFILES, PredictConfig


def test_best_is_the_defaults_and_profiles_set_their_fields():
    assert PredictConfig.for_profile() == PredictConfig()
    for name, values in PROFILES.items():
        cfg = PredictConfig.for_profile(name)
        assert cfg.profile == name and all(getattr(cfg, k) == v for k, v in values.items()), name
    assert PredictConfig.for_profile("fast", flip=True).flip is True          # given options win
    with pytest.raises(InputError, match="unknown profile 'quick'; choose from best, balanced, fast"):
        PredictConfig.for_profile("quick")


def test_cli_passes_only_the_options_given(monkeypatch, tmp_path, capsys):
    seen = {}

    def fake_predict(path, intrinsics, **kwargs):
        seen.update(kwargs)
        raise InputError("stop here")
    monkeypatch.setattr(rgbddog.pipeline, "predict", fake_predict)
    with pytest.raises(SystemExit) as stop:
        main(["predict", str(tmp_path), "--out", str(tmp_path / "o"), "--profile", "fast", "--flip"])
    assert stop.value.code == 2
    assert seen["profile"] == "fast" and seen["flip"] is True and "scales" not in seen and "refine" not in seen
    cfg = PredictConfig.for_profile(**{k: v for k, v in seen.items() if k in PredictConfig.__dataclass_fields__})
    assert cfg.flip is True and cfg.refine == PROFILES["fast"]["refine"] and cfg.scales == (1.0,)
    with pytest.raises(SystemExit) as stop:
        main(["predict", str(tmp_path), "--out", str(tmp_path / "o"), "--profile", "slow"])
    assert stop.value.code == 2
    assert "Invalid value for '--profile'" in capsys.readouterr().err


def test_device_auto_and_checks():
    import torch
    assert resolve_device("auto") == ("cuda:0" if torch.cuda.is_available() else "cpu")
    assert resolve_device("cpu") == "cpu"
    with pytest.raises(InputError, match="is not a device: use auto, cpu, cuda, cuda:N or mps"):
        resolve_device("gpu")
    with pytest.raises(InputError, match="is not a device"):
        PredictConfig(device="tpu").validate()
    if not torch.cuda.is_available():
        with pytest.raises(InputError, match="torch sees no CUDA GPU here.*use --device auto or cpu"):
            resolve_device("cuda")


def test_fast_profile_end_to_end(recording, tmp_path):
    """fast: one network pass and refine.fast; the joints hold one set of bone lengths, the network's stay
    beside them, and no fitted pose is written (no BVH or glTF)."""
    import numpy as np
    import rgbddog
    from rgbddog.body.skeleton import bone_lengths
    pred = rgbddog.predict(recording, profile="fast")
    assert pred.config.flip is False and pred.config.scales == (1.0,) and pred.config.refine == "fast"
    assert pred.fit is None and pred.dog is not None and np.isfinite(pred.joints3d).all()
    spread = lambda j: np.nanstd(bone_lengths(j), axis=0).mean()          # noqa: E731
    assert spread(pred.joints3d) < 0.2 * spread(pred.network_joints3d)     # one length per bone
    names = pred.save(tmp_path / "p", meshes=False, overlays=False)
    assert "joints3d_network.csv" in names and not (tmp_path / "p" / "skeleton.bvh").exists()
