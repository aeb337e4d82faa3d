"""Anatomy versions (docs/anatomy.md, "Version 2"): version 1, the default, builds exactly the dogs the
training data in use was made from; version 2 measures like the breed standards."""
import numpy as np
import pytest

from rgbddog.body.dog import make_dog
from rgbddog.body.params import preset, random_params
from rgbddog.body.stance import neutral_joints

# checksums of the dogs built by the code before anatomy versions existed (commit ec679d2):
# sum |offsets|, sum quats * (1, 2, 3, 4), sum vertices_common * (index % 7 + 1), sum weights * joint
# number (1..43), sum neutral_joints * (1, 2, 3)
V1_CHECKSUMS = {
    "labrador": (5.282950876334803, 42.543985344017365, 11842.565128010334, 70884.63873713354, 64.92858153599404),
    "pug": (2.5683817668714557, 46.56032830451415, 5796.396024299672, 61743.84910862398, 36.69989283879846),
    "dachshund": (2.418473140813897, 42.60753445255146, 5650.170533614504, 66781.25759964986, 34.20831099430418),
    "random:3": (1.9263315505920051, 43.70587082110791, 4416.962345301652, 68425.06348311655, 26.805285905397916),
    "random:11": (5.982553748572988, 41.88081755928363, 14326.881395183107, 73372.96890665937, 82.54550177796634),
}


def _checksums(dog, joints):
    V = dog.vertices_common
    w = np.arange(1, V.size + 1).reshape(V.shape) % 7 + 1.0
    return (float(np.abs(dog.offsets).sum()), float((dog.neutral_quats * np.arange(1, 5)).sum()),
            float((V * w).sum()), float((dog.weights * np.arange(1, 44)).sum()),
            float((joints * np.arange(1, 4)).sum()))


@pytest.mark.parametrize("spec", sorted(V1_CHECKSUMS))
def test_version_1_builds_todays_dogs(spec):
    p = random_params(int(spec.split(":")[1])) if spec.startswith("random:") else preset(spec)
    got = _checksums(make_dog(p, anatomy=1), neutral_joints(p, anatomy=1))
    np.testing.assert_allclose(got, V1_CHECKSUMS[spec], rtol=1e-12, atol=0)


def test_version_1_is_the_default():
    from rgbddog.body.params import PRESET_NAMES
    for name in PRESET_NAMES:
        assert preset(name) == preset(name, 1)
    for seed in range(5):
        assert random_params(seed) == random_params(seed, anatomy=1)
        assert random_params(seed, anatomy=2) != random_params(seed)   # the v2 presets blended, same draws


def test_a_bad_anatomy_version_is_refused():
    from rgbddog.body.params import ParamsError
    from rgbddog.errors import InputError
    assert issubclass(ParamsError, InputError)
    for call in (lambda: preset("labrador", 3), lambda: random_params(1, anatomy=0),
                 lambda: neutral_joints(preset("labrador"), anatomy="2"), lambda: make_dog(preset("pug"), anatomy=True)):
        with pytest.raises(ParamsError, match=r"not an anatomy version; use 1 .* or 2"):
            call()


@pytest.fixture(scope="module")
def anatomy():
    import importlib.util
    import sys
    from pathlib import Path
    script = Path(__file__).resolve().parents[2] / "scripts" / "anatomy_table.py"
    spec = importlib.util.spec_from_file_location("anatomy_table", script)
    mod = importlib.util.module_from_spec(spec)
    sys.modules["anatomy_table"] = mod
    spec.loader.exec_module(mod)
    return mod


MESOCEPHALIC = ("labrador", "border_collie", "german_shepherd", "husky")


@pytest.mark.parametrize("name", MESOCEPHALIC + ("boxer",))
def test_version_2_presets_measure_like_their_standards(anatomy, name):
    from rgbddog.body.mesh import body_primitives
    from rgbddog.body.skeleton import JOINT_INDEX as J
    p = preset(name, 2)
    dog = make_dog(p, anatomy=2)
    m = anatomy.measure(dog)
    flags = anatomy.check(name, m)
    # G1: the asked height is the withers as the standards measure it (behind the shoulder blades)
    assert abs(m["withers_m"] / p.withers_height - 1) < 0.03
    # G3: the mesh's point of shoulder to point of buttock is the asked body length (one correction step)
    assert abs(m["body_len_ratio"] - p.body_length_ratio) < 0.05
    for key in ("body_len_ratio", "chest_depth_ratio", "cfr", "fore_humerus", "fore_scapula"):
        assert not flags[key][4], (key, flags[key])
    assert 0.45 * 0.9 <= m["chest_depth_ratio"] <= 0.55 * 1.1
    # G2: the first neck capsule (chest -> neck01) leaves the withers at the neck's angle, not near-vertically
    prims = body_primitives(p, neutral_joints(p, 2), anatomy=2)
    k = int(np.nonzero((prims.joint == J["spine02"]))[0][1])        # the fore chest, then the first neck capsule
    first = prims.end[k] - prims.start[k]
    elev = np.degrees(np.arctan2(first[1], np.hypot(first[0], first[2])))
    assert abs(elev - p.neck_angle_deg) < 10 and abs(m["neck_angle_deg"] - p.neck_angle_deg) < 15
    assert m["gen_over_back"] < 1.15                                 # no neck hump above the withers
    # G4: a muzzle with a stop; G5, G6: limb segments
    assert (m["cfr"] > 0.3 or name == "boxer") and m["cfr"] > 0.1 and m["stop_crease"] > anatomy.NO_STOP_CREASE
    assert 0.24 <= m["fore_humerus"] <= 0.30
    assert 0.9 <= m["femur_over_scapula"] <= 1.1 and 1.1 <= m["tibia_over_forearm"] <= 1.3


def _capsule_head_profile(p):
    """The dorsal midline profile of a version-2 dog's head on its capsule surface (`mesh.body_field`, the
    surface the mesh is projected onto), sampled as the script's `head_profile` samples the mesh: (joints
    (43, 3), t (n,) along the head axis from the head joint, h (n,) top of the head above the axis), metres."""
    from rgbddog.body.mesh import body_field, body_primitives
    from rgbddog.body.skeleton import JOINT_INDEX as J
    X = neutral_joints(p, 2)
    prims = body_primitives(p, X, anatomy=2)
    o, nose = X[J["head"]], X[J["nose"]]
    L = float(np.linalg.norm(nose - o))
    axis = (nose - o) / L
    up = np.array([0.0, 1.0, 0.0]) - axis[1] * axis
    up /= np.linalg.norm(up)
    t, hh = np.linspace(0.0, 1.3 * L, 130), np.linspace(-0.8 * L, 1.2 * L, 400)
    P = o + t[:, None, None] * axis + hh[None, :, None] * up
    inside = (body_field(P.reshape(-1, 3), prims) < 0).reshape(len(t), len(hh))
    h = np.where(inside.any(1), hh[len(hh) - 1 - np.argmax(inside[:, ::-1], axis=1)], np.nan)
    return X, t, h


def test_every_random_version_2_dog_has_a_muzzle(anatomy):
    """20 random dogs (seeds 0..19): muzzle / skull (CFR) > 0.1 and a stop (version 1: 7 of 50 without a
    muzzle). Measured by the script's stop finder on the capsule surface's midline profile, not the mesh
    (20 builds would take 40 s); the presets above and `anatomy_table.py --anatomy 2 --random` measure the mesh."""
    from types import SimpleNamespace
    for seed in range(20):
        X, t, h = _capsule_head_profile(random_params(seed, anatomy=2))
        lm = anatomy.head_landmarks(SimpleNamespace(neutral_joints=X), (t, h))
        cfr = (lm["tip"] - lm["stop"]) / lm["stop"]
        assert cfr > 0.1 and lm["crease"] > anatomy.NO_STOP_CREASE, (seed, cfr, lm["crease"])


@pytest.mark.parametrize("name", ("whippet", "labrador", "german_shepherd", "rottweiler", "dachshund", "corgi",
                                  "basset_hound"))
def test_version_2_hind_legs_stand(anatomy, name):
    """The standing hind leg (docs/anatomy.md, G7 and G8): metatarsus near vertical ("hock to heel
    perpendicular to the ground"), the stifle bent 100-140 degrees on the long-legged presets and at most 135
    on the short-legged ones (ours: no numeric source; corgi and basset stood on straight legs, 169-170
    degrees), the stifle in front of the hip (G8: not hidden under it), the hock near under the point of
    buttock; G6's bone ratios kept."""
    from rgbddog.body.skeleton import JOINT_INDEX as J
    p = preset(name, 2)
    dog = make_dog(p, anatomy=2)
    m = anatomy.measure(dog)
    X, H = dog.neutral_joints, m["withers_m"]
    assert abs(m["hind_metatarsus_deg"]) <= 12, m["hind_metatarsus_deg"]
    if p.leg_length_ratio > 0.4:
        assert 98 <= m["stifle_deg"] <= 140, m["stifle_deg"]        # STIFLE_DEG 100 at rear_angulation 1
        assert 0.9 <= m["femur_over_scapula"] <= 1.1 and 1.1 <= m["tibia_over_forearm"] <= 1.3
        assert -0.10 <= m["hock_behind_buttock"] <= 0.20, m["hock_behind_buttock"]
    else:
        assert m["stifle_deg"] <= 135, m["stifle_deg"]   # short legs: bent, not a column
        assert m["hock_behind_buttock"] >= -0.35, m["hock_behind_buttock"]   # basset: under its hip (-0.29)
    stifle_ahead = (X[J["lLowerLeg"], 2] - X[J["lLeg"], 2]) / H
    assert 0.05 <= stifle_ahead <= 0.2, stifle_ahead


@pytest.mark.parametrize("name", ("pug", "bulldog"))
def test_version_2_brachycephalic_face_is_round(name):
    """The muzzle's round front (past its capsule's front end) is drawn with the template's muzzle rings
    (`mesh._muzzle_front_v2`), not its 14 cap vertices: before, the pug's and bulldog's faces were one flat
    patch (longest edge 2.0 cap radii, 129 and 159 faces); now 1.4 and 1.5, 204 and 241."""
    from rgbddog.body.dog import _standing_body
    from rgbddog.body.mesh import MUZZLE, _frames, body_primitives, template
    p = preset(name, 2)
    X, V, _ = _standing_body(p, 2)
    prims = body_primitives(p, X, anatomy=2)
    axis = _frames(prims)[0][MUZZLE]
    F = template().faces
    front = (V - prims.end[MUZZLE]) @ axis > 0
    f = F[front[F].all(1)]
    edges = np.linalg.norm(V[f] - V[np.roll(f, 1, axis=1)], axis=2)
    assert len(f) > 180 and edges.max() < 1.6 * prims.radii_end[MUZZLE].mean(), (len(f), edges.max())
