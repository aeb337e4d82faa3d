import numpy as np

from rgbddog.body.dog import make_dog
from rgbddog.body.params import preset
from rgbddog.camera import KINECT_V2, orbit_pose
from rgbddog.render.scene import render_depth
from rgbddog.body.mesh import vertex_normals
from rgbddog.refine.mesh_align import depth_cloud, mesh_cloud_pairs


def test_cloud_matches_the_posed_mesh(dogs):
    dog = dogs["beagle"]
    verts = dog.neutral_vertices
    R, t = orbit_pose(verts.mean(0), 0.0, 70, 20, 2.0)
    depth, mask = render_depth(verts, dog.faces, KINECT_V2, R, t)
    K = (KINECT_V2.fx, KINECT_V2.fy, KINECT_V2.cx, KINECT_V2.cy)
    cloud = depth_cloud(depth, mask, K)
    assert 500 < len(cloud.points) <= 1500
    assert (np.abs(np.linalg.norm(cloud.normals, axis=1) - 1) < 1e-6).all()
    assert ((cloud.normals * cloud.points).sum(1) < 0).all()               # facing the camera
    v_cam = verts @ R.T + t
    vi, pi = mesh_cloud_pairs(v_cam, vertex_normals(v_cam, dog.faces), cloud)
    d = np.linalg.norm(v_cam[vi] - cloud.points[pi], axis=1)
    assert np.median(d) < 0.01, np.median(d)
    # the far side of the dog is not matched: its normals face away from the camera
    far = (vertex_normals(v_cam, dog.faces) * v_cam).sum(1) > 0.7 * np.linalg.norm(v_cam, axis=1)
    assert np.isin(vi, np.flatnonzero(far)).mean() < 0.02
    mi, _ = mesh_cloud_pairs(v_cam, vertex_normals(v_cam, dog.faces), cloud, mutual=True)
    assert 0 < len(mi) < len(vi)
    # a network crop of the same frame gives the same points (crop pixel = a * full pixel + b)
    from rgbddog.data.targets import crop_image, crop_transform
    tf = crop_transform(mask, 128)
    crop = depth_cloud(crop_image(depth, mask, tf), crop_image(mask.astype(float), mask, tf) > 0, K, crop=(tf.a, tf.bx, tf.by))
    from scipy.spatial import cKDTree
    assert np.median(cKDTree(cloud.points).query(crop.points)[0]) < 0.01


def test_unknown_dog_shape_from_bones():
    from rgbddog.body.shape_model import ShapeModel
    from rgbddog.shipped import shape_model_path
    from rgbddog.refine.shape import PART_BONES, SHAPE_COEFFS, estimate_dog
    true = make_dog(preset("corgi"))                       # not in the shipped shape model
    joints = np.repeat(true.neutral_joints[None], 5, 0)
    joints[3] = np.nan                                     # an unusable frame is ignored
    model = ShapeModel.load(shape_model_path())
    dog, coeffs = estimate_dog(model, joints, np.isfinite(joints).all((1, 2)))
    assert coeffs.shape == (SHAPE_COEFFS,)
    mean_dog = model.dog(np.zeros(SHAPE_COEFFS))
    ratio = {p: dog.bone_lengths[b].sum() / true.bone_lengths[b].sum() for p, b in PART_BONES.items()}
    print("estimated / true part lengths:", {p: round(r, 2) for p, r in ratio.items()})
    # the coefficients cannot make an unseen breed exactly (measured with 8: 1.03, 1.04, 0.93, 0.95;
    # with 4: 1.09, 1.05, 0.88, 0.82), but the corgi's short legs are found: far closer than the mean dog's
    assert all(abs(r - 1) < 0.15 for r in ratio.values())
    legs = PART_BONES["legs"]
    assert abs(ratio["legs"] - 1) < 0.1 < abs(mean_dog.bone_lengths[legs].sum() / true.bone_lengths[legs].sum() - 1)
