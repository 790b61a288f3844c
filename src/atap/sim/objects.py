"""Procedural household objects with part labels and ground-truth affordance (object frame).

Every generator takes a ``numpy.random.Generator`` and returns an :class:`ObjectModel` whose
object frame has z up and its origin at the centre of the bottom footprint (the xy bounding
box of the vertices within 1 mm of the lowest point, z = 0, when the object rests upright:
the mug's body axis, the knife's handle). Units are metres and kilograms.

Collision geometry is always a list of convex pieces per part (never one hull over a loop):
walls and rings are chains of convex sectors, handles chains of convex tube segments.
Masses come from part volumes times a material density.

Modules: :mod:`atap.sim.mesh_kernels` (mesh kernels, surface and affordance sampling, densities),
:mod:`atap.sim.targets` (``make_mug`` (affordance: handle), ``make_knife`` (handle), ``make_scissors``
(finger loops)), :mod:`atap.sim.clutter` (``make_box``, ``make_can``, ``make_bottle``, ``make_bowl``,
``make_plate`` and a few pybullet_data meshes via :func:`load_pybullet_data_object`) and
:mod:`atap.sim.mesh_io` (mesh loading, convex decomposition). This module holds the registries by
string id, TARGET_GENERATORS, CLUTTER_GENERATORS (and PYBULLET_DATA_OBJECTS from clutter);
``make_target(category, rng)`` and ``make_clutter(rng, kind=None)`` dispatch on them. It re-exports
the generators and helpers other code imports from here.
"""

from __future__ import annotations

from typing import Callable

import numpy as np

from atap.errors import ObjectSpecError
from atap.sim.clutter import (PYBULLET_DATA_OBJECTS, load_pybullet_data_object, make_bottle, make_bowl, make_box,
                              make_can, make_plate)
from atap.sim.mesh_io import convex_decomposition, load_mesh, pieces_from_obj
from atap.sim.mesh_kernels import N_AFFORDANCE_POINTS, footprint_center, inside_convex, random_rgba, sample_surface
from atap.sim.model import ObjectModel
from atap.sim.targets import make_knife, make_mug, make_scissors

__all__ = [
    "AFFORDANCE_PARTS", "CATEGORIES", "CLUTTER_CATEGORIES", "CLUTTER_GENERATORS", "CLUTTER_KINDS",
    "N_AFFORDANCE_POINTS", "PYBULLET_DATA_OBJECTS", "TARGET_CATEGORIES", "TARGET_GENERATORS", "convex_decomposition",
    "footprint_center", "inside_convex", "load_mesh", "load_pybullet_data_object", "make_bottle", "make_bowl",
    "make_box", "make_can", "make_clutter", "make_knife", "make_mug", "make_plate", "make_scissors", "make_target",
    "pieces_from_obj", "sample_surface",
]

TARGET_GENERATORS: dict[str, Callable[..., ObjectModel]] = {
    "mug": make_mug, "knife": make_knife, "scissors": make_scissors,
}  #: target category -> generator(rng)
CLUTTER_GENERATORS: dict[str, Callable[[np.random.Generator], ObjectModel]] = {
    "box": make_box, "can": make_can, "bottle": make_bottle, "bowl": make_bowl, "plate": make_plate,
}  #: clutter kind -> generator(rng)
AFFORDANCE_PARTS: dict[str, tuple[str, ...]] = {
    "mug": ("handle",), "knife": ("handle",), "scissors": ("loop_left", "loop_right"),
}  #: target category -> names of its affordance parts
TARGET_CATEGORIES = frozenset(TARGET_GENERATORS)
CLUTTER_CATEGORIES = frozenset(CLUTTER_GENERATORS) | {"toy", "clutter"}
CATEGORIES = TARGET_CATEGORIES | CLUTTER_CATEGORIES   #: every category an ObjectModel may carry
CLUTTER_KINDS = tuple(CLUTTER_GENERATORS) + tuple(PYBULLET_DATA_OBJECTS)   #: make_clutter's choices


def make_target(category: str, rng: np.random.Generator) -> ObjectModel:
    """Generate a target object of ``category`` ("mug", "knife" or "scissors")."""
    if category not in TARGET_GENERATORS:
        raise ObjectSpecError(f"unknown target category {category!r}; known: {sorted(TARGET_GENERATORS)}")
    return TARGET_GENERATORS[category](rng)


def make_clutter(rng: np.random.Generator, kind: str | None = None) -> ObjectModel:
    """A clutter object of ``kind`` (one of :data:`CLUTTER_KINDS`), or a uniformly random kind.

    pybullet_data meshes get a random size factor in [0.9, 1.1] and a random colour.
    """
    if kind is None:
        kind = CLUTTER_KINDS[int(rng.integers(len(CLUTTER_KINDS)))]
    if kind in CLUTTER_GENERATORS:
        return CLUTTER_GENERATORS[kind](rng)
    if kind in PYBULLET_DATA_OBJECTS:
        return load_pybullet_data_object(kind, scale=float(rng.uniform(0.9, 1.1)), rgba=random_rgba(rng))
    raise ObjectSpecError(f"unknown clutter kind {kind!r}; known: {list(CLUTTER_KINDS)}")
