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
    got = _checksums(make_dog(p), neutral_joints(p))
    np.testing.assert_allclose(got, V1_CHECKSUMS[spec], rtol=1e-12, atol=0)
