import numpy as np

from rgbddog.body import skeleton as sk


def test_joint_order_and_names_match_the_dataset():
    assert sk.NUM_JOINTS == 43
    assert sk.JOINT_NAMES[:3] == ("root", "spine01", "spine02")
    assert sk.JOINT_NAMES[19:21] == ("head", "nose")
    assert sk.JOINT_NAMES[21:25] == ("lEarInner", "lEarOuter", "rEarInner", "rEarOuter")
    assert sk.JOINT_NAMES[35] == "tailBase" and sk.JOINT_NAMES[42] == "tailEnd"


def test_hierarchy():
    P = dict(zip(sk.JOINT_NAMES, sk.PARENTS))
    name = lambda i: sk.JOINT_NAMES[i]
    assert P["root"] == -1
    assert name(P["lShoulder"]) == name(P["rShoulder"]) == name(P["neck01"]) == "spine02"
    assert name(P["lEarInner"]) == "head" and name(P["lEarOuter"]) == "lEarInner"
    assert name(P["lLeg"]) == name(P["tailBase"]) == "root"
    assert name(P["tailEnd"]) == "tail6" and name(P["nose"]) == "head"


def test_dof_table_totals_95_and_83_without_ears():
    table = sk.dof_table()
    assert sum(table.values()) == 95
    assert sum(v for n, v in table.items() if sk.JOINT_INDEX[n] not in sk.EAR_JOINTS) == 83
    assert table["lEarInner"] + table["lEarOuter"] + table["rEarInner"] + table["rEarOuter"] == 12
    assert table["lShoulder"] == 6 and table["root"] == 6


def test_mirror_groups_and_weights():
    assert np.array_equal(sk.MIRROR[sk.MIRROR], np.arange(43))
    assert len(sk.SYMMETRIC_PAIRS) == 13
    for left, right in sk.SYMMETRIC_PAIRS:
        assert sk.JOINT_NAMES[left][1:] == sk.JOINT_NAMES[right][1:]
    groups = sk.GROUPS
    assert sorted(groups["Head"] + groups["Body"] + groups["Tail"]) == list(range(43))
    assert len(groups["Head"]) == 10 and len(groups["Tail"]) == 8
    assert sk.W1.shape == (43,) and sk.W1[0] == 5 and sk.W1[22] == 0


def test_bone_lengths_shape():
    joints = np.random.default_rng(0).normal(size=(5, 43, 3))
    assert sk.bone_lengths(joints).shape == (5, 42)
