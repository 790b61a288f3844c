"""The out-of-family object set (data/out_of_family, scripts/make_out_of_family.py): targets built
unlike the procedural generator, loadable as user objects and used as scene targets."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import trimesh

from atap.sim.scenes import sample_scene
from atap.sim.user_objects import load_user_objects

ROOT = Path(__file__).resolve().parents[1]
OBJECTS = ROOT / "data" / "out_of_family" / "objects.yaml"


def test_every_target_category_has_at_least_three_out_of_family_objects():
    models = load_user_objects(OBJECTS)
    by_cat = {}
    for m in models:
        by_cat.setdefault(m.category, []).append(m)
        assert m.params["generator"] == "user" and len(m.affordance_points) > 500
        assert {p.name for p in m.parts} == {"body", "affordance"}
    assert {c: len(v) >= 3 for c, v in by_cat.items()} == {"mug": True, "knife": True, "scissors": True}


def test_committed_set_is_what_the_script_writes(tmp_path):
    subprocess.run([sys.executable, str(ROOT / "scripts" / "make_out_of_family.py"), "--out", str(tmp_path)],
                   check=True, capture_output=True)
    committed = sorted(p.name for p in OBJECTS.parent.iterdir())
    assert sorted(p.name for p in tmp_path.iterdir()) == committed
    assert (tmp_path / "objects.yaml").read_text() == OBJECTS.read_text()
    for name in committed:
        if name.endswith(".obj"):       # same geometry; floats may differ in the last digit across CPUs
            a = trimesh.load(tmp_path / name, force="mesh", process=False)
            b = trimesh.load(OBJECTS.parent / name, force="mesh", process=False)
            assert a.faces.shape == b.faces.shape, name
            va, vb = (np.round(m.vertices, 6) for m in (a, b))          # order-free (hull vertex order)
            np.testing.assert_allclose(va[np.lexsort(va.T)], vb[np.lexsort(vb.T)], atol=2e-6, err_msg=name)


@pytest.mark.parametrize("task,category", [("mug-pour", "mug"), ("knife-cut", "knife"), ("scissors-cut", "scissors")])
def test_scenes_use_an_out_of_family_target(task, category):
    world, scene = sample_scene(task, 0, objects_file=str(OBJECTS))
    try:
        model = world.model(scene.target_id)
        assert model.category == category and model.name.startswith("ood_")
    finally:
        world.close()
