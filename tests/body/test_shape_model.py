import numpy as np
import pytest

from rgbddog.body.shape_model import ShapeModel, ShapeModelError, build_shape_model


@pytest.fixture(scope="module")
def model(dogs):
    return build_shape_model([d for n, d in dogs.items() if n != "beagle"])


def test_all_components_reproduce_a_training_dog(dogs, model):
    d = dogs["dachshund"]
    rebuilt = model.dog(model.encode(d))
    assert np.abs(rebuilt.offsets - d.offsets).max() < 1e-6
    assert np.abs(rebuilt.neutral_joints - d.neutral_joints).max() < 1e-6
    assert np.abs(rebuilt.vertices_common - d.vertices_common).max() < 1e-6


def test_fit_to_bone_lengths_of_an_unseen_dog(dogs, model):
    beagle = dogs["beagle"]
    mean_dog = model.dog([])
    fitted = model.dog(model.fit_bone_lengths(beagle.bone_lengths, k=4))
    err = lambda d: np.abs(d.bone_lengths - beagle.bone_lengths).mean()
    assert err(fitted) < 0.5 * err(mean_dog)
    assert np.linalg.norm(fitted.neutral_joints - beagle.neutral_joints, axis=1).mean() < 0.08


def test_save_and_load(tmp_path, model):
    path = model.save(tmp_path / "shape.npz")
    loaded = ShapeModel.load(path)
    assert np.allclose(loaded.dog([1.0, -0.5]).neutral_vertices, model.dog([1.0, -0.5]).neutral_vertices)
    (tmp_path / "bad.npz").write_bytes(b"not a zip")
    with pytest.raises(ShapeModelError):
        ShapeModel.load(tmp_path / "bad.npz")
    with pytest.raises(ShapeModelError, match="not found"):
        ShapeModel.load(tmp_path / "missing.npz")
