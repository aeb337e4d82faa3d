import numpy as np
import pytest

from rgbddog.body.coat import brushed, coat_field, coated, joint_gain
from rgbddog.body.mesh import vertex_normals
from rgbddog.body.dog import make_dog
from rgbddog.body.params import load_params
from rgbddog.body.skeleton import JOINT_INDEX


@pytest.fixture(scope="module")
def dog():
    return make_dog(load_params("beagle"))


def test_vertex_normals_of_a_cube_point_outward():
    from rgbddog.render.scene import box_mesh
    v, f = box_mesh((0.0, 0.0, 0.0), (2.0, 2.0, 2.0))
    n = vertex_normals(v, f)
    assert np.allclose(np.linalg.norm(n, axis=1), 1) and (np.sum(n * v, axis=1) > 0).all()


def test_the_coat_pushes_the_surface_out_and_keeps_the_rest(dog):
    c = coated(dog, 0.02, np.random.default_rng(0))
    push = c.vertices_common - dog.vertices_common
    out = np.sum(push * vertex_normals(dog.vertices_common, dog.faces), axis=1)
    assert (out > 0).all() and 0.2 * 0.02 * 0.2 < out.min() and out.max() < 0.02 * 1.8 + 1e-9
    assert c.faces is dog.faces and c.weights is dog.weights and np.array_equal(c.offsets, dog.offsets)
    assert np.allclose(c.neutral_joints, dog.neutral_joints)          # the skeleton does not move
    # longer on the tail than on the paws; seeded
    main_bone = dog.weights.argmax(1)
    tail, paw = main_bone >= JOINT_INDEX["tail1"], main_bone == JOINT_INDEX["lFoot"]
    assert np.linalg.norm(push[tail], axis=1).mean() > 2 * np.linalg.norm(push[paw], axis=1).mean()
    again = coated(dog, 0.02, np.random.default_rng(0))
    assert np.array_equal(again.vertices_common, c.vertices_common)
    assert coated(dog, 0.0, np.random.default_rng(0)) is dog


def test_coat_field_is_in_unit_range_and_varies(dog):
    f = coat_field(dog.vertices_common, np.random.default_rng(3))
    assert f.min() == 0 and f.max() == 1 and f.std() > 0.1
    assert joint_gain().shape == (43,)


def test_a_brush_thickens_the_tail_alone_most_along_its_middle(dog):
    b = brushed(dog, 0.05, np.random.default_rng(0))
    push = np.linalg.norm(b.vertices_common - dog.vertices_common, axis=1)
    main_bone = dog.weights.argmax(1)
    assert push.max() <= 0.05 + 1e-9
    no_tail = dog.weights[:, JOINT_INDEX["tailBase"]:].sum(1) == 0
    assert no_tail.sum() > 0.8 * len(push) and np.allclose(push[no_tail], 0.0)           # trunk, legs, head
    mid = push[main_bone == JOINT_INDEX["tail3"]].mean()
    assert mid > 0.03 and mid > 1.5 * push[main_bone == JOINT_INDEX["tailBase"]].mean()
    out = np.sum((b.vertices_common - dog.vertices_common) * vertex_normals(dog.vertices_common, dog.faces), axis=1)
    assert (out >= -1e-12).all()
    assert np.allclose(b.neutral_joints, dog.neutral_joints) and b.faces is dog.faces
    assert brushed(dog, 0.0, np.random.default_rng(0)) is dog
