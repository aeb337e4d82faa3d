"""Rebuild the shared dog mesh template (src/rgbddog/assets/template_mesh.npz).

Run after changing the reference dog or the capsules in rgbddog.body.mesh:
    .venv/bin/python scripts/build_template.py
Every dog, and every saved shape model, uses this topology: rebuilding it
invalidates saved shape models.
"""
import numpy as np
import trimesh

from rgbddog.body.mesh import TEMPLATE_ASSET, build_template_mesh

verts, faces = build_template_mesh()
mesh = trimesh.Trimesh(verts, faces, process=False)
assert mesh.is_watertight and mesh.euler_number == 2, "template must be one closed genus-0 surface"
TEMPLATE_ASSET.parent.mkdir(parents=True, exist_ok=True)
tmp = TEMPLATE_ASSET.with_suffix(".tmp.npz")
np.savez_compressed(tmp, vertices=verts.astype(np.float32), faces=faces.astype(np.int32))
tmp.replace(TEMPLATE_ASSET)
print(f"wrote {TEMPLATE_ASSET}: {len(verts)} vertices, {len(faces)} faces, watertight")
