"""Write the out-of-family object set: targets built unlike atap's procedural generator.

The shape prior's unconstrained parameters (handle reach and width, ring size) sit at the
generator's means, so scenes built from the generator test the prior on its own family. These
objects are built from trimesh primitives with other shapes and proportions:

* mugs: a square handle, a D-shaped handle set low, a tapered cup with a high round handle, a wide
  short cup with a small handle;
* knives: a finger guard, a cleaver, a long round handle;
* scissors: asymmetric loops (one round, one oval), large loops, thick plastic rings.

``--set dev`` writes a second, development set with other shapes again (an oval, a large C and a
trapezoid mug handle; flat-wide, tapered and octagonal knife handles; long oval, small thin and
one-big-loop scissors) to ``data/out_of_family_dev``: out-of-family robustness is tuned on it, never
on the evaluation set.

Output (committed): ``data/out_of_family/objects.yaml`` plus, per object, the visual mesh, the
affordance mesh and the convex collision pieces as OBJ files. Use it with
``atap bench --objects data/out_of_family/objects.yaml`` (evaluation only: never tune on it).

    .venv/bin/python scripts/make_out_of_family.py [--set eval|dev] [--out DIR]
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import trimesh
import yaml


# ------------------------------------------------------------------------------------------ primitives
def box(extents, center) -> trimesh.Trimesh:
    m = trimesh.creation.box(extents=extents)
    m.apply_translation(center)
    return m


def rod(p0, p1, radius: float, sections: int = 20) -> trimesh.Trimesh:
    """Cylinder of ``radius`` from p0 to p1."""
    p0, p1 = np.asarray(p0, float), np.asarray(p1, float)
    return trimesh.creation.cylinder(radius=radius, segment=np.stack([p0, p1]), sections=sections)


def cup(r_bottom: float, r_top: float, height: float, wall: float, base: float, n: int = 48
        ) -> tuple[trimesh.Trimesh, list[trimesh.Trimesh]]:
    """Open cup (revolved wall + base), radius linear in z; and its convex pieces (16 wall sectors
    and the base disc)."""
    profile = np.array([[0.0, 0.0], [r_bottom, 0.0], [r_top, height], [r_top - wall, height],
                        [r_bottom - wall, base], [0.0, base]])
    mesh = trimesh.creation.revolve(profile, sections=n)
    pieces = [trimesh.creation.cylinder(radius=r_bottom, height=base, sections=n).apply_translation([0, 0, base / 2])]
    for k in range(16):
        th = np.linspace(2 * np.pi * k / 16, 2 * np.pi * (k + 1) / 16, 4)
        pts = []
        for z, r_out in ((base, r_bottom + (r_top - r_bottom) * base / height), (height, r_top)):
            for r in (r_out, r_out - wall):
                pts += [[r * np.cos(t), r * np.sin(t), z] for t in th]
        pieces.append(trimesh.convex.convex_hull(np.array(pts)))
    return mesh, pieces


def path_tube(points: np.ndarray, half_w: float, half_t: float) -> tuple[trimesh.Trimesh, list[trimesh.Trimesh]]:
    """A handle swept along the polyline ``points`` (N, 3) in the x-z plane with a rectangular
    section (half_w along y, half_t in the x-z plane): one box per segment, slightly overlapping."""
    parts = []
    for p0, p1 in zip(points[:-1], points[1:]):
        d = p1 - p0
        length = float(np.linalg.norm(d))
        angle = np.arctan2(d[0], d[2])                      # rotation about y taking +z to d
        m = trimesh.creation.box(extents=[2 * half_t, 2 * half_w, length + 2 * half_t])
        m.apply_transform(trimesh.transformations.rotation_matrix(angle, [0, 1, 0]))
        m.apply_translation((p0 + p1) / 2)
        parts.append(m)
    return trimesh.util.concatenate(parts), parts


def ring(center, rx: float, ry: float, wire: float, n_pieces: int = 16) -> tuple[trimesh.Trimesh, list[trimesh.Trimesh]]:
    """A flat loop (torus of wire radius ``wire``, elliptical centreline rx × ry) lying on z = 0,
    and its convex pieces (n_pieces sectors)."""
    t = trimesh.creation.torus(major_radius=1.0, minor_radius=wire, major_sections=64, minor_sections=16)
    v = t.vertices.copy()
    rho = np.linalg.norm(v[:, :2], axis=1)
    scale = (rho - 1.0)                                     # radial offset from the unit centreline
    ang = np.arctan2(v[:, 1], v[:, 0])
    v[:, 0] = (rx + scale) * np.cos(ang)
    v[:, 1] = (ry + scale) * np.sin(ang)
    v[:, 2] += wire
    mesh = trimesh.Trimesh(v + np.asarray(center, float), t.faces)
    pieces = []
    for k in range(n_pieces):
        a = np.linspace(2 * np.pi * k / n_pieces, 2 * np.pi * (k + 1) / n_pieces, 3)
        phi = np.linspace(0, 2 * np.pi, 12, endpoint=False)
        A, F = np.meshgrid(a, phi)
        r = 1.0 + wire * np.cos(F)
        pts = np.stack([(rx - 1 + r) * np.cos(A), (ry - 1 + r) * np.sin(A), wire + wire * np.sin(F)], -1).reshape(-1, 3)
        pieces.append(trimesh.convex.convex_hull(pts + np.asarray(center, float)))
    return mesh, pieces


def plate_hull(outline_xy: np.ndarray, z0: float, z1: float) -> trimesh.Trimesh:
    """Convex prism over a convex outline (N, 2) between heights z0 and z1."""
    pts = np.concatenate([np.c_[outline_xy, np.full(len(outline_xy), z0)], np.c_[outline_xy, np.full(len(outline_xy), z1)]])
    return trimesh.convex.convex_hull(pts)


# ------------------------------------------------------------------------------------------ objects
def mug(name, r_bottom, r_top, height, handle_pts, half_w, half_t, rgba):
    body, body_pieces = cup(r_bottom, r_top, height, wall=0.004, base=0.005)
    handle, handle_pieces = path_tube(np.asarray(handle_pts, float), half_w, half_t)
    return name, "mug", [body, handle], handle, body_pieces + handle_pieces, 0.30, rgba


def mugs():
    r = 0.04
    square = [[r - 0.004, 0, 0.075], [r + 0.032, 0, 0.075], [r + 0.032, 0, 0.025], [r - 0.004, 0, 0.025]]
    th = np.linspace(np.pi / 2, -np.pi / 2, 9)              # D: a half-ellipse set low on the cup
    d_shape = np.c_[r - 0.004 + 0.026 * np.cos(th), np.zeros(9), 0.035 + 0.025 * np.sin(th)]
    t_top, t_r = 0.10, 0.045                                # tapered cup, handle high up
    th2 = np.linspace(np.pi / 2, -np.pi / 2, 9)
    high = np.c_[t_r - 0.006 + 0.024 * np.cos(th2), np.zeros(9), 0.075 + 0.018 * np.sin(th2)]
    wide_r = 0.055
    th3 = np.linspace(np.pi / 2, -np.pi / 2, 7)
    small = np.c_[wide_r - 0.004 + 0.020 * np.cos(th3), np.zeros(7), 0.038 + 0.018 * np.sin(th3)]
    return [
        mug("ood_mug_square_handle", r, r, 0.095, square, 0.009, 0.006, (0.85, 0.85, 0.8, 1)),
        mug("ood_mug_d_handle_low", r, r, 0.10, d_shape, 0.007, 0.005, (0.3, 0.5, 0.8, 1)),
        mug("ood_mug_tapered_high_handle", 0.03, t_r, t_top, high, 0.006, 0.006, (0.8, 0.4, 0.3, 1)),
        mug("ood_mug_wide_small_handle", wide_r, wide_r, 0.07, small, 0.005, 0.0045, (0.4, 0.7, 0.4, 1)),
    ]


def knife(name, blade_outline, blade_t, handle_parts, guard, rgba):
    blade = plate_hull(np.asarray(blade_outline, float), 0.0, blade_t)
    parts = [blade] + ([guard] if guard is not None else [])
    handle = trimesh.util.concatenate(handle_parts)
    return name, "knife", parts + handle_parts, handle, parts + handle_parts, 0.15, rgba


def knives():
    blade = [[0.0, -0.012], [0.15, -0.006], [0.17, 0.004], [0.0, 0.012]]
    guard_knife = knife("ood_knife_finger_guard", blade, 0.003,
                        [box([0.10, 0.022, 0.018], [-0.055, 0, 0.009])],
                        box([0.012, 0.045, 0.026], [-0.002, 0, 0.013]), (0.2, 0.2, 0.2, 1))
    cleaver = knife("ood_cleaver", [[0.0, -0.04], [0.17, -0.04], [0.17, 0.045], [0.0, 0.045]], 0.004,
                    [rod([-0.115, 0, 0.011], [0.002, 0, 0.011], 0.011)], None, (0.45, 0.3, 0.2, 1))
    round_knife = knife("ood_knife_round_handle", [[0.0, -0.009], [0.16, -0.003], [0.175, 0.002], [0.0, 0.009]],
                        0.0025, [rod([-0.13, 0, 0.009], [0.002, 0, 0.009], 0.009)], None, (0.7, 0.1, 0.1, 1))
    return [guard_knife, cleaver, round_knife]


def scissors(name, loop_a, loop_b, blade_len, rgba):
    (ca, rxa, rya, wa), (cb, rxb, ryb, wb) = loop_a, loop_b
    la, pa = ring(ca, rxa, rya, wa)
    lb, pb = ring(cb, rxb, ryb, wb)
    z = min(wa, wb)
    blades = [plate_hull(np.array([[0, -0.006], [blade_len, -0.001], [blade_len, 0.001], [0, 0.003]]) + [0.0, 0.002],
                         z - 0.0012, z + 0.0004),
              plate_hull(np.array([[0, 0.006], [blade_len, 0.001], [blade_len, -0.001], [0, -0.003]]) - [0.0, 0.002],
                         z - 0.0004, z + 0.0012)]
    shanks = [box([abs(ca[0]) + 0.004, 0.006, 2 * z], [ca[0] / 2, ca[1] / 2, z]),
              box([abs(cb[0]) + 0.004, 0.006, 2 * z], [cb[0] / 2, cb[1] / 2, z])]
    loops = trimesh.util.concatenate([la, lb])
    return name, "scissors", [la, lb] + blades + shanks, loops, pa + pb + blades + shanks, 0.08, rgba


def scissors_set():
    return [
        scissors("ood_scissors_asymmetric", ([-0.035, 0.018, 0], 0.011, 0.011, 0.003),
                 ([-0.045, -0.02, 0], 0.022, 0.014, 0.003), 0.09, (0.1, 0.3, 0.8, 1)),
        scissors("ood_scissors_large_loops", ([-0.04, 0.024, 0], 0.021, 0.019, 0.0035),
                 ([-0.04, -0.024, 0], 0.021, 0.019, 0.0035), 0.10, (0.9, 0.6, 0.1, 1)),
        scissors("ood_scissors_thick_rings", ([-0.03, 0.019, 0], 0.014, 0.013, 0.005),
                 ([-0.03, -0.019, 0], 0.014, 0.013, 0.005), 0.085, (0.2, 0.6, 0.3, 1)),
    ]


def dev_set():
    """The development set: other shapes again, for tuning out-of-family robustness without
    touching the evaluation set above."""
    r = 0.036
    th = np.linspace(np.pi / 2, -np.pi / 2, 9)              # an oval handle at mid height
    oval = np.c_[r - 0.004 + 0.030 * np.cos(th), np.zeros(9), 0.05 + 0.022 * np.sin(th)]
    r_tall = 0.032                                          # tall narrow cup, a large C handle
    c_big = np.c_[r_tall - 0.004 + 0.028 * np.cos(th), np.zeros(9), 0.065 + 0.04 * np.sin(th)]
    trapezoid = [[r - 0.004, 0, 0.08], [r + 0.03, 0, 0.07], [r + 0.03, 0, 0.035], [r - 0.004, 0, 0.025]]
    dev_mugs = [
        mug("dev_mug_oval_handle", r, r, 0.09, oval, 0.008, 0.0055, (0.9, 0.9, 0.9, 1)),
        mug("dev_mug_tall_c_handle", r_tall, r_tall, 0.12, c_big, 0.0065, 0.005, (0.5, 0.2, 0.6, 1)),
        mug("dev_mug_trapezoid_handle", 0.038, 0.042, 0.09, trapezoid, 0.0075, 0.0055, (0.9, 0.7, 0.2, 1)),
    ]
    blade = [[0.0, -0.014], [0.14, -0.008], [0.165, 0.006], [0.0, 0.014]]
    dev_knives = [
        knife("dev_knife_flat_wide_handle", blade, 0.003, [box([0.11, 0.028, 0.014], [-0.057, 0, 0.007])], None,
              (0.1, 0.1, 0.3, 1)),
        knife("dev_knife_tapered_handle", [[0.0, -0.01], [0.15, -0.004], [0.17, 0.003], [0.0, 0.01]], 0.0025,
              [box([0.05, 0.026, 0.02], [-0.027, 0, 0.01]), box([0.06, 0.018, 0.016], [-0.08, 0, 0.008])], None,
              (0.3, 0.5, 0.2, 1)),
        knife("dev_knife_octagonal_handle", [[0.0, -0.022], [0.15, -0.02], [0.16, 0.024], [0.0, 0.024]], 0.0035,
              [trimesh.creation.cylinder(radius=0.012, segment=[[-0.12, 0, 0.012], [0.002, 0, 0.012]], sections=8)],
              None, (0.6, 0.4, 0.1, 1)),
    ]
    dev_scissors = [
        scissors("dev_scissors_long_ovals", ([-0.045, 0.016, 0], 0.022, 0.01, 0.003),
                 ([-0.045, -0.016, 0], 0.022, 0.01, 0.003), 0.09, (0.8, 0.1, 0.5, 1)),
        scissors("dev_scissors_small_thin", ([-0.03, 0.016, 0], 0.012, 0.012, 0.0025),
                 ([-0.03, -0.016, 0], 0.012, 0.012, 0.0025), 0.08, (0.2, 0.2, 0.2, 1)),
        scissors("dev_scissors_one_big_loop", ([-0.03, 0.015, 0], 0.01, 0.01, 0.004),
                 ([-0.05, -0.025, 0], 0.026, 0.017, 0.004), 0.10, (0.1, 0.6, 0.7, 1)),
    ]
    return dev_mugs + dev_knives + dev_scissors


def write_pieces(path: Path, pieces: list[trimesh.Trimesh]) -> None:
    """One OBJ with every convex piece as its own vertex group (atap's collision_mesh format)."""
    lines, off = [], 1
    for i, p in enumerate(pieces):
        h = p.convex_hull
        lines.append(f"o piece{i}")
        lines += [f"v {x:.6f} {y:.6f} {z:.6f}" for x, y, z in h.vertices]
        lines += [f"f {a + off} {b + off} {c + off}" for a, b, c in h.faces]
        off += len(h.vertices)
    path.write_text("\n".join(lines) + "\n")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--set", choices=("eval", "dev"), default="eval",
                    help="eval: the evaluation set (never tune on it); dev: the development set")
    ap.add_argument("--out", default=None, help="default: data/out_of_family (eval) or data/out_of_family_dev (dev)")
    a = ap.parse_args()
    out = Path(a.out or ("data/out_of_family" if a.set == "eval" else "data/out_of_family_dev"))
    out.mkdir(parents=True, exist_ok=True)
    entries = []
    objects = mugs() + knives() + scissors_set() if a.set == "eval" else dev_set()
    for name, category, visual, affordance, pieces, mass, rgba in objects:
        trimesh.util.concatenate(visual).export(out / f"{name}.obj")
        affordance.export(out / f"{name}_affordance.obj")
        write_pieces(out / f"{name}_collision.obj", pieces)
        entries.append({"name": name, "category": category, "mesh": f"{name}.obj",
                        "affordance_mesh": f"{name}_affordance.obj", "collision_mesh": f"{name}_collision.obj",
                        "mass": mass, "rgba": [float(c) for c in rgba]})
    header = ("# Out-of-family targets (scripts/make_out_of_family.py): built unlike atap's procedural\n"
              + ("# generator. Evaluation only: atap bench --objects data/out_of_family/objects.yaml\n" if a.set == "eval"
                 else "# generator. Development set (tune on it): atap bench --objects data/out_of_family_dev/objects.yaml\n"))
    (out / "objects.yaml").write_text(header + yaml.safe_dump({"objects": entries}, sort_keys=False))
    print(f"wrote {len(entries)} objects to {out}")


if __name__ == "__main__":
    main()
