"""`rgbddog view`: one self-contained HTML file; the skinned mesh's data lines up with the skeleton; with
/usr/bin/chromium, scripts/check_viewer.sh renders it (no console error, not blank, frames differ, mesh)."""
import base64
import json
import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from rgbddog.body.rotations import quat_to_matrix
from rgbddog.body.skeleton import JOINT_NAMES, NUM_JOINTS, PARENTS
from rgbddog.cli import main
from rgbddog.errors import InputError
from rgbddog.io.joints_csv import read_joints3d
from rgbddog.viz.viewer import frame_points, quantised_weights, viewer_html, write_viewer

MAX_BYTES = 2_000_000     # three.js ~0.67 MB + 8 frames of points and joints (~0.25 MB) + the mesh (~0.23 MB)
REPO = Path(__file__).resolve().parents[2]
CHROMIUM = Path("/usr/bin/chromium")


@pytest.fixture(scope="module")
def pred(recording, tmp_path_factory):
    import rgbddog
    out = tmp_path_factory.mktemp("pred")
    rgbddog.predict(recording, refine="none", flip=False, scales=(1.0,)).save(out)
    return out


@pytest.fixture(scope="module")
def refined(recording, tmp_path_factory):
    """A prediction with a refinement (the fitted dog; animation.glb in the floor frame) -> (Prediction, folder)."""
    import rgbddog
    out = tmp_path_factory.mktemp("refined")
    p = rgbddog.predict(recording, refine="prior", flip=False, scales=(1.0,))
    p.save(out, overlays=False, meshes=False)
    return p, out


def page_data(html: str) -> dict:
    m = re.search(r'<script id="rgbddog-data" type="application/json">(.*?)</script>', html, re.S)
    return json.loads(m.group(1))


def test_one_self_contained_file(pred, recording, tmp_path):
    out = write_viewer(pred, tmp_path / "viewer.html", recording=recording)
    assert [p.name for p in tmp_path.iterdir()] == ["viewer.html"]          # atomic: no temporary left
    html = out.read_text()
    assert out.stat().st_size < MAX_BYTES
    assert "@license" in html and "Copyright 2010-2023 Three.js Authors" in html and "SPDX-License-Identifier: MIT" in html
    tags = re.findall(r"<(?:script|link|img|iframe)\b[^>]*>", html, re.I)
    assert tags and not any(re.search(r"\b(?:src|href)\s*=", t, re.I) for t in tags), tags
    assert not re.search(r"""(?:src|href)\s*=\s*["']?https?:""", html, re.I)
    assert html.count("<script") == html.count("</script>") == 4    # error hook, data, three.js text, scene module
    frames, joints, scores = read_joints3d(pred / "joints3d.csv")
    d = page_data(html)
    assert d["frames"] == frames.tolist() and len(d["parents"]) == NUM_JOINTS
    j = np.frombuffer(base64.b64decode(d["joints"]), "<f4").reshape(-1, NUM_JOINTS, 3)
    np.testing.assert_allclose(j, joints, atol=1e-6)
    np.testing.assert_allclose(np.frombuffer(base64.b64decode(d["scores"]), "<f4").reshape(-1, NUM_JOINTS), scores, atol=1e-6)
    assert len(d["points"]["dog"]) == len(d["points"]["background"]) == len(frames) == 8
    for k, b in enumerate(d["points"]["dog"]):
        p = np.frombuffer(base64.b64decode(b), "<i2").reshape(-1, 3) / 1000.0
        assert len(p) > 200, k
        # the dog's points lie around its predicted joints
        assert np.linalg.norm(np.median(p, 0) - np.median(joints[k], 0)) < 0.25


def test_skeleton_only_without_recording(pred):
    d = page_data(viewer_html(pred))
    assert d["points"] is None and len(d["frames"]) == 8
    assert d["skin"] is None                       # --refine none: no animation.glb, no mesh (the page says so)


def decode(b64: str, dtype: str, *shape) -> np.ndarray:
    return np.frombuffer(base64.b64decode(b64), dtype).reshape(*shape)


def page_pose(skin: dict, k: int) -> tuple[np.ndarray, np.ndarray]:
    """Frame k as the page draws it (three.js: bone world = parent world @ local; skin = world @ inverse
    bind; weights /255), without the display turn -> (joints (43, 3), vertices (V, 3)) camera frame."""
    rot = decode(skin["rot"], "<f4", -1, NUM_JOINTS, 4)[k].astype(float)
    pos = decode(skin["pos"], "<f4", -1, NUM_JOINTS, 3)[k].astype(float)
    world = np.zeros((NUM_JOINTS, 4, 4))
    for j, p in enumerate(PARENTS):
        local = np.eye(4)
        local[:3, :3] = quat_to_matrix(rot[j, [3, 0, 1, 2]] / np.linalg.norm(rot[j]))
        local[:3, 3] = pos[j]
        world[j] = local if p < 0 else world[p] @ local
    ibm = decode(skin["ibm"], "<f4", NUM_JOINTS, 4, 4).transpose(0, 2, 1)       # column-major
    verts = decode(skin["vertices"], "<f4", -1, 3).astype(float)
    idx = decode(skin["joints"], "u1", -1, 4).astype(int)
    w = decode(skin["weights"], "u1", -1, 4) / 255.0
    m = np.einsum("vk,vkij->vij", w, (world @ ibm)[idx])
    return world[:, :3, 3], np.einsum("vij,vj->vi", m[:, :3, :3], verts) + m[:, :3, 3]


def test_mesh_lines_up_with_the_skeleton(refined, recording):
    """The page's mesh, skinned as three.js does, is predict's posed mesh (Dog.pose, camera frame) and its
    bones are the fitted skeleton's joints (joints3d.csv is that fit blended with the network's joints,
    within a few cm): mesh, skeleton and cloud share the camera frame though animation.glb is in the
    floor frame."""
    p, out = refined
    assert json.loads((out / "frame.json").read_text())["frame"] == "floor"
    html = viewer_html(out, recording)
    assert len(html.encode()) < MAX_BYTES                          # 1.15 MB measured
    d = page_data(html)
    skin = d["skin"]
    assert decode(skin["fitted"], "u1", -1).tolist() == (~p.fit.flagged).astype(int).tolist()
    assert len(base64.b64decode(skin["faces"])) == p.dog.faces.size * 2              # uint16 indices
    joints_csv = decode(d["joints"], "<f4", -1, NUM_JOINTS, 3)
    for k in np.flatnonzero(~p.fit.flagged):
        joints, verts = page_pose(skin, k)
        want = p.dog.pose(p.fit.quats[k:k + 1], p.fit.joints_cam[k:k + 1, 0], p.fit.translations[k:k + 1])[0]
        assert np.abs(verts - want).max() < 2e-3, k                      # uint8 weights: < 2 mm
        assert np.abs(joints - p.fit.joints_cam[k]).max() < 1e-4, k
        assert np.abs(joints - joints_csv[k]).max() < 0.1, k


def test_weights_quantised_to_sum_one():
    w = np.random.default_rng(0).dirichlet(np.ones(4), 500)
    w[:100, 2:] = 0
    w[:100] /= w[:100].sum(1, keepdims=True)
    q = quantised_weights(w)
    assert q.dtype == np.uint8 and (q.astype(int).sum(1) == 255).all()
    assert np.abs(q / 255.0 - w).max() < 2.5 / 255 and (q[:100, 2:] == 0).all()


def test_flagged_frames_and_a_foreign_glb(refined, tmp_path):
    _, out = refined
    pred = tmp_path / "p"
    shutil.copytree(out, pred)
    csv = pred / "joints3d.csv"
    lines = csv.read_text().splitlines()
    col = lines[0].split(",").index("flagged")
    row = lines[3].split(",")
    row[col] = "1"
    csv.write_text("\n".join(lines[:3] + [",".join(row)] + lines[4:]) + "\n")
    assert decode(page_data(viewer_html(pred))["skin"]["fitted"], "u1", -1).tolist() == [1, 1, 0, 1, 1, 1, 1, 1]
    csv.write_text("\n".join(lines[:-1]) + "\n")                                   # one frame fewer
    with pytest.raises(InputError, match="animation.glb' has 8 frames but joints3d.csv 7"):
        viewer_html(pred)
    glb = (pred / "animation.glb").read_bytes()
    name = f'"name":"{JOINT_NAMES[5]}"'.encode()
    (pred / "animation.glb").write_bytes(glb.replace(name, name[:8] + b"x" * (len(name) - 9) + b'"'))   # same length
    with pytest.raises(InputError, match="not the animated 43-joint dog"):
        viewer_html(pred)
    (pred / "animation.glb").write_bytes(b"not a glb at all, just some bytes")
    with pytest.raises(InputError, match="not a binary glTF"):
        viewer_html(pred)


def test_frame_points_subsamples():
    depth = np.full((60, 80), 2000, np.uint16)
    depth[:5] = 0
    mask = np.zeros((60, 80), bool)
    mask[20:40, 20:60] = True
    dog, bg = frame_points(depth, mask, type("C", (), dict(fx=100.0, fy=100.0, cx=40.0, cy=30.0))(), dog_points=100)
    assert dog.shape == (100, 3) and dog.dtype == np.int16 and (dog[:, 2] == 2000).all()
    assert 0 < len(bg) <= (60 // 8 + 1) * (80 // 8) and (bg[:, 2] == 2000).all()


def test_cli_writes_and_bad_inputs(pred, recording, tmp_path, capsys):
    out = tmp_path / "v.html"
    main(["view", str(pred), "--recording", str(recording), "--out", str(out)])
    assert out.is_file() and "wrote" in capsys.readouterr().out
    for args in (["view", str(tmp_path / "nothing"), "--out", str(tmp_path / "x.html")],     # no joints3d.csv
                 ["view", str(pred), "--out", str(tmp_path / "x.png")]):                      # wrong suffix
        with pytest.raises(SystemExit) as e:
            main(args)
        assert e.value.code == 2
        err = capsys.readouterr().err
        assert err.startswith("error:") and err.count("\n") == 1
    assert not (tmp_path / "x.html").exists() and not (tmp_path / "x.png").exists()


def test_recording_without_the_frames(pred, recording, tmp_path):
    rec = tmp_path / "rec"
    shutil.copytree(recording, rec)
    for sub in ("depth", "mask"):
        (rec / sub / "000005.png").unlink()
    with pytest.raises(InputError, match="lacks 1 of the 8"):
        viewer_html(pred, rec)


def check_viewer(html: Path, work: Path) -> subprocess.CompletedProcess:
    return subprocess.run(["bash", str(REPO / "scripts" / "check_viewer.sh"), str(html)], capture_output=True,
                          text=True, timeout=300, env={"PATH": "/usr/bin:/bin", "KEEP": str(work), "HOME": str(work),
                                                       "CHROMIUM": str(CHROMIUM), "PY": sys.executable})


@pytest.mark.skipif(not CHROMIUM.exists(), reason="needs /usr/bin/chromium (apt-get install -y chromium)")
def test_renders_in_headless_chromium(refined, pred, recording, tmp_path):
    """scripts/check_viewer.sh: no console error, not blank, frame 5 differs from frame 0, mesh pixels
    present with a mesh and absent without one; a page that throws or logs a console error fails."""
    page = write_viewer(refined[1], tmp_path / "mesh.html", recording=recording)
    r = check_viewer(page, tmp_path / "mesh")
    assert r.returncode == 0 and "mesh on" in r.stdout, r.stdout + r.stderr
    r = check_viewer(write_viewer(pred, tmp_path / "none.html", recording=recording), tmp_path / "none")
    assert r.returncode == 0 and "mesh none" in r.stdout, r.stdout + r.stderr
    for k, bad in enumerate(("noSuchFunction();", "console.error('bad data');")):      # a throw, a console error
        broken = tmp_path / f"broken{k}.html"
        broken.write_text(page.read_text().replace("showFrame(0); frameFromHash();", f"showFrame(0); {bad}"))
        r = check_viewer(broken, tmp_path / f"broken{k}")
        assert r.returncode == 1 and "status 'error: " in r.stdout and "FAILED" in r.stdout, r.stdout + r.stderr
