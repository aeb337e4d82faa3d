"""The animated glTF reads back to the same skinned mesh as our own LBS."""
import json
import struct

import numpy as np

from rgbddog.body.dog import make_dog
from rgbddog.body.params import preset
from rgbddog.body.rotations import quat_to_matrix
from rgbddog.body.skeleton import JOINT_NAMES, PARENTS
from rgbddog.io.gltf import write_glb


def read_glb(path):
    data = path.read_bytes()
    magic, version, total = struct.unpack_from("<4sII", data)
    assert magic == b"glTF" and version == 2 and total == len(data)
    n_js, _ = struct.unpack_from("<I4s", data, 12)
    doc = json.loads(data[20:20 + n_js])
    n_bin, kind = struct.unpack_from("<I4s", data, 20 + n_js)
    assert kind == b"BIN\0"
    binary = data[28 + n_js:28 + n_js + n_bin]
    sizes = {"SCALAR": 1, "VEC3": 3, "VEC4": 4, "MAT4": 16}
    dtypes = {5126: "<f4", 5123: "<u2", 5125: "<u4"}

    def accessor(i):
        a = doc["accessors"][i]
        v = doc["bufferViews"][a["bufferView"]]
        arr = np.frombuffer(binary, dtypes[a["componentType"]], a["count"] * sizes[a["type"]], v["byteOffset"])
        return arr.reshape(a["count"], -1).astype(np.float64)
    return doc, accessor


def test_glb_skins_like_our_lbs(tmp_path):
    dog = make_dog(preset("beagle"))
    rng = np.random.default_rng(0)
    T = 3
    quats = dog.neutral_quats[None].repeat(T, 0) + rng.normal(0, 0.1, (T, 43, 4))
    quats /= np.linalg.norm(quats, axis=-1, keepdims=True)
    root = np.array([[0.1, 0.2, 3.0]]) + rng.normal(0, 0.05, (T, 3))
    trans = np.zeros((T, 43, 3))
    trans[:, 5] = 0.01
    path = write_glb(tmp_path / "dog.glb", dog.vertices_common, dog.faces, dog.weights, dog.offsets, quats, root,
                     trans, 1 / 30)
    doc, accessor = read_glb(path)
    assert [n["name"] for n in doc["nodes"][2:]] == list(JOINT_NAMES)
    skin = doc["skins"][0]
    ibm = accessor(skin["inverseBindMatrices"]).reshape(-1, 4, 4).transpose(0, 2, 1)
    prim = doc["meshes"][0]["primitives"][0]
    verts = accessor(prim["attributes"]["POSITION"])
    joints = accessor(prim["attributes"]["JOINTS_0"]).astype(int)
    weights = accessor(prim["attributes"]["WEIGHTS_0"])
    # sample the animation at frame k, run glTF's skinning, compare with Dog.pose turned to y-up
    k = 2
    local = {}
    for ch in doc["animations"][0]["channels"]:
        s = doc["animations"][0]["samplers"][ch["sampler"]]
        local[(ch["target"]["node"], ch["target"]["path"])] = accessor(s["output"])[k]
    turn = np.diag([1.0, -1.0, -1.0, 1.0])
    world = np.zeros((43, 4, 4))
    for j in range(43):
        x, y, z, w = local[(2 + j, "rotation")]
        m = np.eye(4)
        m[:3, :3] = quat_to_matrix(np.array([w, x, y, z]))
        m[:3, 3] = local[(2 + j, "translation")]
        world[j] = (turn if PARENTS[j] < 0 else world[PARENTS[j]]) @ m
    skin_m = world @ ibm
    v_h = np.concatenate([verts, np.ones((len(verts), 1))], 1)
    ours_gltf = np.einsum("vk,vkij,vj->vi", weights, skin_m[joints], v_h)[:, :3]
    expected = dog.pose(quats[k:k + 1], root[k:k + 1], trans[k:k + 1])[0] * np.array([1.0, -1.0, -1.0])
    assert np.abs(ours_gltf - expected).max() < 1e-4
    import trimesh                         # an independent reader opens it
    scene = trimesh.load(path)
    assert sum(len(g.vertices) for g in scene.geometry.values()) == len(dog.vertices_common)


def test_glb_meets_the_validators_skinning_rules(tmp_path):
    """What the Khronos validator checks (scripts/check_gltf.sh runs it): a joint slot with zero weight
    names joint 0 (ACCESSOR_JOINTS_USED_ZERO_WEIGHT), the skinned mesh node is a scene root and
    nobody's child (NODE_SKINNED_MESH_NON_ROOT), weights sum to 1."""
    dog = make_dog(preset("beagle"))
    T = 2
    quats = dog.neutral_quats[None].repeat(T, 0)
    path = write_glb(tmp_path / "dog.glb", dog.vertices_common, dog.faces, dog.weights, dog.offsets, quats,
                     np.zeros((T, 3)), None, 1 / 30)
    doc, accessor = read_glb(path)
    prim = doc["meshes"][0]["primitives"][0]
    joints = accessor(prim["attributes"]["JOINTS_0"]).astype(int)
    weights = accessor(prim["attributes"]["WEIGHTS_0"])
    assert (weights == 0).any()                       # the dog has vertices with < 4 joints: the case is tested
    assert not (joints[weights == 0] != 0).any()
    assert np.abs(weights.sum(1) - 1).max() < 1e-6
    for w_row, j_row in zip(weights, joints):          # no joint twice among a vertex's non-zero weights
        used = j_row[w_row > 0]
        assert len(set(used.tolist())) == len(used)
    skinned = [i for i, n in enumerate(doc["nodes"]) if "skin" in n]
    assert skinned == [1]
    roots = doc["scenes"][doc.get("scene", 0)]["nodes"]
    children = {c for n in doc["nodes"] for c in n.get("children", [])}
    assert set(skinned) <= set(roots) and not set(skinned) & children
    assert 2 in doc["nodes"][0]["children"] and 2 not in roots   # the skeleton's root stays under the turn
