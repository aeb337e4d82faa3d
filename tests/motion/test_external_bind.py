"""Other people's meshes as our Dog (motion.external_bind): make_dog unchanged by the refactor it needed,
and, when the shared Quaternius folder is here, the binding, our motions driving it, its own clips."""
from pathlib import Path

import numpy as np
import pytest

from rgbddog.body.dog import make_dog
from rgbddog.body.kinematics import forward_kinematics, linear_blend_skinning, rest_joints, skinning_matrices
from rgbddog.body.mesh import body_primitives, skinning_weights, template, transfer_template
from rgbddog.body.params import load_params
from rgbddog.body.skeleton import JOINT_INDEX, MIRROR, NUM_JOINTS, PARENTS
from rgbddog.body.stance import common_pose, neutral_joints
from conftest import shared_meshes


def _make_dog_before(params, joints=None):
    """make_dog as it was before `dog_from_standing` was split out of it (commit 0df23dc), verbatim."""
    from rgbddog.body.dog import Dog, measure_withers_height
    params = params.validate()
    X = neutral_joints(params) if joints is None else np.asarray(joints, dtype=np.float64)
    prims = body_primitives(params, X)
    verts = transfer_template(prims)
    weights = skinning_weights(verts, prims, params.withers_height)
    lift = -verts[:, 1].min()
    X = X + [0.0, lift, 0.0]
    verts = verts + [0.0, lift, 0.0]
    if joints is None:
        scale = params.withers_height / measure_withers_height(verts, X)
        X, verts = X * scale, verts * scale
    offsets, quats = common_pose(X)
    _, transforms = forward_kinematics(offsets, quats[None], X[0][None])
    A = np.einsum("vj,jik->vik", weights, skinning_matrices(transforms, rest_joints(offsets))[0])
    verts_common = np.linalg.solve(A[:, :, :3], (verts - A[:, :, 3])[..., None])[..., 0]
    return Dog(params.name, offsets, quats, verts_common, template().faces, weights, params)


@pytest.mark.parametrize("given_joints", [False, True])
def test_make_dog_is_bit_identical_after_the_refactor(given_joints):
    p = load_params("beagle")
    X = neutral_joints(p.validate()) * 1.1 if given_joints else None
    new, old = make_dog(p, X), _make_dog_before(p, X)
    for field in ("offsets", "neutral_quats", "vertices_common", "faces", "weights"):
        a, b = getattr(new, field), getattr(old, field)
        assert a.dtype == b.dtype and a.shape == b.shape and a.tobytes() == b.tobytes(), field
    assert new.name == old.name and new.params == old.params


# ---------------------------------------------------------------- the Quaternius dogs, when present

MESHES = shared_meshes()
NAMES = ("UAAP_Husky", "UAAP_ShibaInu", "UAAP_Wolf", "UAAP_Fox", "Farm2018_Pug", "Pack2017_Wolf", "Pack2017_Cat")
needs_meshes = pytest.mark.skipif(MESHES is None,
                                  reason="the shared Quaternius meshes are not here (set RGBDDOG_SHARED_MESHES)")


def _path(name: str) -> Path:
    path = MESHES / f"{name}.glb"
    if not path.is_file():
        pytest.skip(f"{path} not here")
    return path


@needs_meshes
@pytest.mark.parametrize("name", NAMES)
def test_dog_from_external(name):
    from rgbddog.io.glb_skinned import rest_nodes
    from rgbddog.motion.external_bind import bind_external
    from rgbddog.motion.external_rigs import external_joints, shared_joints, transform_points
    ext = bind_external(_path(name), withers_height=0.55)
    dog = ext.dog
    V = len(ext.asset.vertices)
    assert dog.vertices_common.shape == (V, 3) and dog.weights.shape == (V, NUM_JOINTS)
    assert dog.faces is ext.asset.faces and dog.params is None and dog.name == name
    assert np.isfinite(dog.offsets).all() and np.isfinite(dog.vertices_common).all()
    assert np.allclose(dog.weights.sum(1), 1.0) and ((dog.weights > 0).sum(1) <= 4).all() and (dog.weights >= 0).all()
    # the standing skeleton is the mapped one where the rig has the joint; all 43 are there
    mapped = transform_points(ext.transform, external_joints(ext.asset, ext.rig, rest_nodes(ext.asset)))
    shared = shared_joints(ext.rig)
    assert np.isfinite(dog.neutral_joints).all()
    assert np.linalg.norm(dog.neutral_joints[shared] - mapped[shared], axis=1).max() < 0.01
    # un-posing is exact: the neutral mesh is the file's rest mesh in our frame
    rest = transform_points(ext.transform, ext.asset.vertices)
    assert np.abs(dog.neutral_vertices - rest).max() < 1e-6
    # the unshared joints sit on the body: inside the mesh's box, shoulders above the elbows
    lo, hi = rest.min(0) - 0.02, rest.max(0) + 0.02
    assert ((dog.neutral_joints >= lo) & (dog.neutral_joints <= hi)).all()
    X = dog.neutral_joints
    for s in "lr":
        assert X[JOINT_INDEX[f"{s}Shoulder"], 1] > X[JOINT_INDEX[f"{s}Arm"], 1] > X[JOINT_INDEX[f"{s}Forearm"], 1]
        assert (X[JOINT_INDEX[f"{s}Shoulder"], 0] > 0) == (s == "l")


@needs_meshes
def test_the_rules_find_the_joints_a_rig_has():
    """complete_joints on the UAAP dogs, made to complete the ears, wrists and stifles they do have:
    close to the artist's bones (ear tips from the head's vertices, 1-2 cm at 0.55 m withers)."""
    import rgbddog.motion.external_bind as eb
    real = eb.shared_joints
    names = ("lEarInner", "lEarOuter", "rEarInner", "rEarOuter", "lWrist", "rWrist", "lLowerLeg", "rLowerLeg")

    def fewer(rig):
        s = real(rig).copy()
        s[[JOINT_INDEX[n] for n in names]] = False
        return s
    for name in ("UAAP_Husky", "UAAP_Wolf"):
        ext = eb.bind_external(_path(name))
        X, V = ext.dog.neutral_joints, ext.dog.neutral_vertices
        try:
            eb.shared_joints = fewer
            Y = eb.complete_joints(np.where(fewer("uaap")[:, None], X, np.nan), "uaap", V)
        finally:
            eb.shared_joints = real
        err = {n: float(np.linalg.norm(Y[JOINT_INDEX[n]] - X[JOINT_INDEX[n]])) for n in names}
        assert max(err[n] for n in names if "EarOuter" in n) < 0.02, err
        assert max(err.values()) < 0.04, err


@needs_meshes
@pytest.mark.parametrize("name", ["UAAP_Husky", "Farm2018_Pug"])
def test_our_walk_drives_it_and_the_mesh_follows(name):
    from rgbddog.motion.external_bind import _BONES, dog_from_external
    from rgbddog.motion.generate import ActionSpec, generate
    dog = dog_from_external(_path(name))
    motion, _ = generate(dog, ActionSpec("walk", 1.0, seed=0))
    idx = np.arange(0, motion.num_frames, 6)
    joints, tf = forward_kinematics(motion.offsets, motion.quats[idx], motion.root_pos[idx], motion.translations[idx])
    verts = linear_blend_skinning(dog.vertices_common, dog.weights, tf, dog.rest_joints)
    assert np.isfinite(verts).all() and np.isfinite(joints).all()
    assert np.ptp(joints[:, 0, 2]) > 0.1                      # it walks
    dom = np.argmax(dog.weights, 1)

    def to_dominant_bone(P, X):
        out = np.full(len(P), np.inf)
        for o, c in _BONES:
            a, ab = X[o], X[c] - X[o]
            t = np.clip((P - a) @ ab / (ab @ ab), 0, 1)
            out = np.where(dom == o, np.minimum(out, np.linalg.norm(P - a - t[:, None] * ab, axis=1)), out)
        return out
    d0 = to_dominant_bone(dog.neutral_vertices, dog.neutral_joints)
    change = np.array([np.abs(to_dominant_bone(v, j) - d0) for v, j in zip(verts, joints)])
    # each vertex keeps its distance to its main bone within a few cm (skin stretch at the shoulder, as on
    # our own presets: 3.8 cm for the preset husky); nothing is left behind
    assert change.max() < 0.07 and np.percentile(change, 99) < 0.02


@needs_meshes
@pytest.mark.parametrize("name,clip", [("UAAP_Husky", "Walk"), ("UAAP_Husky", "Death"), ("Farm2018_Pug", "Walk"),
                                       ("Pack2017_Cat", "Walking")])
def test_its_own_clips_with_our_joints(name, clip):
    from rgbddog.io.glb_skinned import clip_duration
    from rgbddog.motion.external_bind import bind_external, clip_frames
    ext = bind_external(_path(name), withers_height=0.4)
    times = np.linspace(0.0, clip_duration(ext.asset, clip), 4)
    verts, joints = clip_frames(ext, clip, times)
    assert verts.shape == (4, len(ext.asset.vertices), 3) and joints.shape == (4, NUM_JOINTS, 3)
    assert np.isfinite(verts).all() and np.isfinite(joints).all()
    for v, j in zip(verts, joints):
        lo, hi = v.min(0) - 0.03, v.max(0) + 0.03
        assert ((j >= lo) & (j <= hi)).all()
    # bones keep their lengths within the rigs' own slack (the pug's clips stretch their bones by up to
    # 15% of the withers; a rule riding on two bones)
    lengths = np.linalg.norm(joints[:, 1:] - joints[:, PARENTS[1:]], axis=2)
    assert (np.ptp(lengths, axis=0) < 0.2 * 0.4).all()


@needs_meshes
def test_scale_and_mirror():
    from rgbddog.motion.external_bind import dog_from_external, mirror_dog, scale_dog
    from rgbddog.motion.generate import ActionSpec, generate
    from rgbddog.motion.poseset import mirror_motion
    dog = dog_from_external(_path("Pack2017_Wolf"))            # the least symmetric file
    big = scale_dog(dog, 1.5)
    assert np.allclose(big.neutral_joints, 1.5 * dog.neutral_joints) and np.allclose(big.neutral_vertices,
                                                                                       1.5 * dog.neutral_vertices)
    m = mirror_dog(dog)
    flip = np.array([-1.0, 1.0, 1.0])
    assert np.allclose(m.neutral_joints, dog.neutral_joints[MIRROR] * flip)
    assert np.allclose(m.neutral_vertices, dog.neutral_vertices * flip)
    # a mirrored motion on the mirrored dog is the mirror image of the motion on the dog
    motion, _ = generate(dog, ActionSpec("walk", 0.5, seed=0))
    mm = mirror_motion(motion)
    assert np.allclose(mm.offsets, m.offsets)
    a = dog.pose(motion.quats[::10], motion.root_pos[::10], motion.translations[::10])
    b = m.pose(mm.quats[::10], mm.root_pos[::10], mm.translations[::10])
    assert np.abs(b - a * flip).max() < 1e-9


@needs_meshes
def test_complete_joints_without_vertices():
    from rgbddog.motion.external_bind import bind_external, complete_joints
    from rgbddog.motion.external_rigs import shared_joints
    ext = bind_external(_path("Farm2018_Pug"))
    X = np.where(shared_joints("farm2018")[:, None], ext.dog.neutral_joints, np.nan)
    Y = complete_joints(X, "farm2018")
    assert np.isfinite(Y).all()
    assert np.array_equal(Y[shared_joints("farm2018")], X[shared_joints("farm2018")])


@needs_meshes
def test_the_tail_bones_of_each_rig():
    from rgbddog.io.glb_skinned import read_glb
    from rgbddog.motion.external_rigs import detect_rig, tail_bones
    found = {}
    for name in ("UAAP_Fox", "Pack2017_Cat", "Farm2018_Pug"):
        asset = read_glb(MESHES / f"{name}.glb")
        found[name] = tail_bones(asset, detect_rig(asset))
    assert found["UAAP_Fox"][:2] == ("Tail1", "Tail2") and len(found["UAAP_Fox"]) >= 8
    assert found["Pack2017_Cat"] == ("Bone.004", "Bone.005", "Bone.006", "Bone.007")
    assert found["Farm2018_Pug"] == ()                           # its rig has no tail we map
