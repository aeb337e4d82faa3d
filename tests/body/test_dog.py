import numpy as np
import pytest
import trimesh

from rgbddog.body.dog import measure_withers_height
from rgbddog.body.mesh import body_primitives, body_field, template, transfer_template
from rgbddog.body.params import PARAM_SPECS, PRESET_NAMES, ParamsError, params_from_dict, preset, random_params
from rgbddog.body.skeleton import JOINT_INDEX as J


def test_presets_cover_toy_to_giant_with_enough_parameters():
    assert len(PRESET_NAMES) >= 18 and len(PARAM_SPECS) >= 15
    heights = [preset(n).withers_height for n in PRESET_NAMES]
    assert min(heights) <= 0.2 and max(heights) >= 0.75
    for name in ("chihuahua", "dachshund", "corgi", "pug", "beagle", "bulldog", "whippet", "greyhound",
                 "border_collie", "labrador", "german_shepherd", "husky", "boxer", "dalmatian", "poodle",
                 "great_dane", "saint_bernard"):
        assert name in PRESET_NAMES


def test_random_dogs_are_reproducible_and_valid():
    a, b, c = random_params(7), random_params(7), random_params(8)
    assert a == b and a != c
    for seed in range(30):
        random_params(seed).validate()


def test_bad_params_are_refused():
    with pytest.raises(ParamsError, match="unknown breed"):
        preset("wolfhound_xl")
    with pytest.raises(ParamsError, match="out of range"):
        params_from_dict({"withers_height": 2.0})
    with pytest.raises(ParamsError, match="unknown dog parameter"):
        params_from_dict({"leg_lenght": 0.5})
    with pytest.raises(ParamsError, match="finite number"):
        params_from_dict({"bulk": float("nan")})
    with pytest.raises(ParamsError, match="name"):
        params_from_dict({"name": "../etc"})


def test_template_is_closed_and_on_the_reference_surface():
    from rgbddog.body.mesh import reference_primitives
    tpl = template()
    mesh = trimesh.Trimesh(tpl.vertices, tpl.faces, process=False)
    assert mesh.is_watertight and mesh.euler_number == 2
    assert 2000 <= len(tpl.vertices) <= 6000
    # the packaged asset must match the capsules in the code (rebuild with scripts/build_template.py)
    assert np.abs(body_field(tpl.vertices, reference_primitives())).max() < 2e-3


def test_every_dog_shares_topology_and_is_watertight(dogs):
    faces = template().faces
    for name, dog in dogs.items():
        assert np.array_equal(dog.faces, faces)
        mesh = trimesh.Trimesh(dog.neutral_vertices, dog.faces, process=False)
        assert mesh.is_watertight, name
        assert mesh.volume > 0, name


def test_neutral_fk_and_lbs_reproduce_the_stance(dogs):
    for name, dog in dogs.items():
        prims = body_primitives(dog.params)
        standing = transfer_template(prims)
        # the mesh lies on the dog's implicit body (within 1% of its height)
        assert np.abs(body_field(standing, prims)).max() < 0.01 * dog.params.withers_height + 2e-3
        # LBS of the common-pose mesh by the neutral rotations is the standing mesh, on the floor
        standing[:, 1] -= standing[:, 1].min()
        scale = dog.neutral_vertices[:, 1].max() / standing[:, 1].max()
        assert np.abs(dog.neutral_vertices - scale * standing).max() < 1e-8, name


def test_skinning_weights(dogs):
    for dog in dogs.values():
        w = dog.weights
        assert w.shape == (len(dog.vertices_common), 43)
        assert np.allclose(w.sum(1), 1) and (w >= 0).all()
        assert ((w > 0).sum(1) <= 4).all()


def test_anatomy_looks_like_a_dog(dogs):
    for name, dog in dogs.items():
        X, V, p = dog.neutral_joints, dog.neutral_vertices, dog.params
        H = p.withers_height
        assert abs(V[:, 1].min()) < 1e-9 and X[:, 1].min() >= 0          # standing on the floor
        # withers height measured on the mesh above the shoulder blades
        assert abs(measure_withers_height(V, X) - H) < 1e-6, name
        for s in "lr":
            assert X[J[f"{s}Forearm"], 2] < X[J[f"{s}Arm"], 2]            # elbow behind the shoulder joint
            assert X[J[f"{s}LowerLeg"], 2] > X[J[f"{s}Leg"], 2]           # stifle in front of the hip
            assert X[J[f"{s}Ankle"], 2] < X[J[f"{s}LowerLeg"], 2]         # hock behind the stifle
            assert X[J[f"{s}Finger"], 2] > X[J[f"{s}Hand"], 2]            # toes point forward
        assert X[J["nose"], 2] == X[:, 2].max()                           # the nose leads
        assert X[J["tailEnd"], 2] < X[J["root"], 2]
        assert (np.sign(X[[J["lArm"], J["lLeg"], J["lEarInner"]], 0]) > 0).all()   # x is the dog's left
        # chest deeper than the belly: the underline under the ribs is lower than under the loin
        mid = np.abs(V[:, 0]) < 0.05 * H
        chest = mid & (np.abs(V[:, 2] - X[J["spine01"], 2] - 0.1 * H) < 0.05 * H)
        loin = mid & (np.abs(V[:, 2] - 0.3 * X[J["spine01"], 2]) < 0.05 * H)
        assert V[chest & (V[:, 1] > 0.3 * H * p.leg_length_ratio), 1].min() < V[loin & (V[:, 1] > 0.3 * H * p.leg_length_ratio), 1].min()
    gsd, beagle = dogs["german_shepherd"].neutral_joints, dogs["beagle"].neutral_joints
    assert gsd[J["lEarOuter"], 1] > gsd[J["head"], 1] and beagle[J["lEarOuter"], 1] < beagle[J["lEarInner"], 1]
