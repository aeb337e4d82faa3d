"""Dog specs: a preset, a params JSON, or the shape.json `rgbddog predict` writes (issue 17: round trips)."""
import json

import numpy as np
import pytest

from rgbddog.body.params import EstimatedShape, ParamsError, dog_from_spec, load_params, preset, read_dog_spec
from rgbddog.body.shape_model import ShapeModel
from rgbddog.shipped import shape_model_path


def _shape_json(path, dog, coeffs, shape="estimate"):
    """What pipeline.run writes with a refinement."""
    path.write_text(json.dumps({"shape": shape, "coefficients": None if coeffs is None else [float(c) for c in coeffs],
                                "bone_lengths_m": [float(b) for b in dog.bone_lengths]}, indent=1) + "\n")
    return str(path)


def test_an_estimated_shape_json_rebuilds_the_same_dog(tmp_path):
    from rgbddog.refine.sequence import choose_dog
    from rgbddog.refine.shape import estimate_dog
    model = ShapeModel.load(shape_model_path())
    target = model.dog(np.array([0.8, -0.5, 0.3]))              # a dog the estimate has to find
    joints = target.neutral_joints[None] + np.random.default_rng(0).normal(0, 0.002, (4, 43, 3))
    dog, coeffs = estimate_dog(model, joints)
    spec = _shape_json(tmp_path / "shape.json", dog, coeffs)
    assert isinstance(read_dog_spec(spec), EstimatedShape)
    again, c2 = dog_from_spec(spec)
    assert np.abs(again.bone_lengths - dog.bone_lengths).max() < 1e-6 and np.array_equal(c2, coeffs)
    assert np.abs(again.vertices_common - dog.vertices_common).max() < 1e-9
    chosen, c3, _ = choose_dog(spec, joints, shape_model_path())         # what predict --shape runs
    assert np.abs(chosen.bone_lengths - dog.bone_lengths).max() < 1e-6 and np.array_equal(c3, coeffs)
    with pytest.raises(ParamsError, match="estimated dog"):           # no DogParams for it
        load_params(spec)


def test_a_given_dogs_shape_json_is_its_preset(tmp_path, dogs):
    spec = _shape_json(tmp_path / "shape.json", dogs["beagle"], None, shape="beagle")
    assert load_params(spec) == preset("beagle")
    dog, coeffs = dog_from_spec(spec)
    assert coeffs is None and np.abs(dog.bone_lengths - dogs["beagle"].bone_lengths).max() < 1e-9


@pytest.mark.parametrize("content,needle", [
    ({"shape": "estimate", "coefficients": "0.1,0.2"}, "coefficients must be a list"),
    ({"shape": "estimate", "coefficients": [0.1, float("nan")]}, "coefficients must be a list"),
    ({"shape": "estimate", "coefficients": [0.1], "bone_lengths_m": [0.1] * 5}, "list of 42"),
    ({"shape": "estimate", "coefficients": [0.1], "dog": 1}, "unknown key"),
    ({"shape": "estimate", "coefficients": None}, "no coefficients"),
    ({"shape": "estimate", "coefficients": [0.0] * 500}, "the shape model has"),
    ({"shape": "estimate", "coefficients": [0.5], "bone_lengths_m": [0.1] * 42}, "another model"),
])
def test_malformed_shape_json_one_line_error(tmp_path, content, needle):
    (tmp_path / "s.json").write_text(json.dumps(content).replace("NaN", "NaN"))
    with pytest.raises(ParamsError, match=needle) as e:
        dog_from_spec(str(tmp_path / "s.json"))
    assert "\n" not in str(e.value)


def test_a_shape_json_may_not_point_to_another(tmp_path):
    (tmp_path / "a.json").write_text(json.dumps({"shape": "beagle", "coefficients": None}))
    (tmp_path / "b.json").write_text(json.dumps({"shape": str(tmp_path / "a.json"), "coefficients": None}))
    with pytest.raises(ParamsError, match="another shape.json"):
        read_dog_spec(str(tmp_path / "b.json"))
