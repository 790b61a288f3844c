"""Regenerate the small user-object fixtures next to this script (run from anywhere).

mug.obj: a mug (revolved body + torus-arc handle, boolean union, metres);
mug_handle.ply: the mug's handle surface (faces outside the body radius);
block.stl: an L-shaped block in centimetres (the YAML scales it by 0.01).
"""

from pathlib import Path

import numpy as np
import trimesh

HERE = Path(__file__).resolve().parent
R, H, WALL, BOTTOM = 0.04, 0.095, 0.005, 0.007


def mug_meshes() -> tuple[trimesh.Trimesh, trimesh.Trimesh]:
    """(whole mug, handle surface) in metres, z up, body axis at the origin."""
    body = trimesh.creation.revolve(np.array([[0, 0], [R, 0], [R, H], [R - WALL, H], [R - WALL, BOTTOM],
                                              [0, BOTTOM]]), sections=28)
    torus = trimesh.creation.torus(0.025, 0.006, major_sections=24, minor_sections=10)
    torus.apply_transform(trimesh.transformations.rotation_matrix(np.pi / 2, [1, 0, 0]))
    torus.apply_translation([R, 0, 0.05])
    core = trimesh.creation.cylinder(radius=R - 0.002, height=0.2, sections=28)
    core.apply_translation([0, 0, 0.05])
    handle = trimesh.boolean.difference([torus, core], engine="manifold")
    mug = trimesh.boolean.union([body, handle], engine="manifold")
    outside = np.linalg.norm(mug.triangles_center[:, :2], axis=1) > R + 0.0005
    return mug, mug.submesh([np.flatnonzero(outside)], append=True)


def block_cm() -> trimesh.Trimesh:
    """L-shaped block, 6 x 4 x 3 cm, in centimetres."""
    a = trimesh.creation.box(extents=(6, 4, 1.5))
    a.apply_translation((0, 0, 0.75))
    b = trimesh.creation.box(extents=(2, 4, 1.5))
    b.apply_translation((2, 0, 2.25))
    return trimesh.boolean.union([a, b], engine="manifold")


if __name__ == "__main__":
    mug, handle = mug_meshes()
    mug.export(HERE / "mug.obj")
    handle.export(HERE / "mug_handle.ply")
    block_cm().export(HERE / "block.stl")
