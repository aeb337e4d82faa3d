import numpy as np
import torch

from rgbddog.motion.generate import ActionSpec, generate
from rgbddog.prior.features import prior_features
from rgbddog.prior.gplvm import HGPLVM, Node


def test_two_leaf_hierarchy_learns_and_reconstructs(dogs):
    motion, _ = generate(dogs["beagle"], ActionSpec("trot", seconds=2.0))
    y = prior_features(motion.quats[::2], motion.translations[::2])
    y = (y - y.mean(0)) / (y.std(0) + 1e-3)                       # normalised, as the paper
    y = torch.from_numpy(y).float()
    a, b = Node("front", 2, data=y[:, :40]), Node("back", 2, data=y[:, 40:])
    model = HGPLVM(Node("root", 2, children=[a, b]))
    torch.manual_seed(0)
    hist = model.fit(iters=150)
    assert hist[-1] < hist[0] and np.isfinite(hist[-1])
    lat = {name: x for name, (_, x) in model.fitted().items()}
    rec = model.reconstruct(a, lat["front"])
    rel = float((rec - a.data).pow(2).mean() / a.data.pow(2).mean())
    assert rel < 0.1, rel
    # the root's posterior mean gives the leaves' latents back
    kids = model.reconstruct(model.root, lat["root"])
    assert float((kids[:, :2] - lat["front"]).pow(2).mean() / lat["front"].pow(2).mean()) < 0.2


def test_dog_prior_reconstructs_its_training_poses(dogs, tmp_path):
    from rgbddog.body.kinematics import forward_kinematics
    from rgbddog.prior.features import features_to_pose
    from rgbddog.prior.pose_prior import build_prior, reconstruct_training
    dog = dogs["beagle"]
    parts = [generate(dog, ActionSpec(a, seconds=2.0, seed=1))[0] for a in ("walk", "sit")]
    quats = np.concatenate([m.quats[::3] for m in parts])
    trans = np.concatenate([m.translations[::3] for m in parts])
    prior = build_prior(quats, trans, max_poses=120, iters=200)
    rows = reconstruct_training(prior)
    assert len(rows) == len(quats)                          # fewer poses than max_poses: all kept, in order
    q, t = features_to_pose(rows, quats, trans)
    root = np.zeros((len(q), 3))
    j_true, _ = forward_kinematics(dog.offsets, quats, root, trans)
    j_rec, _ = forward_kinematics(dog.offsets, q, root, t)
    err_mm = 1000 * np.linalg.norm(j_rec - j_true, axis=-1).mean()
    print(f'prior reconstruction of training poses: {err_mm:.1f} mm')
    assert err_mm < 25, err_mm
    from rgbddog.prior.pose_prior import load_prior, save_prior
    save_prior(prior, tmp_path / "prior.npz")
    back = reconstruct_training(load_prior(tmp_path / "prior.npz"))
    assert np.allclose(back, rows, atol=1e-5)
