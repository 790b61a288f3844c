"""Grasp generators by string id (``ATAPConfig.grasp_generator``): the registry and its factory."""

from __future__ import annotations

from typing import Any, Callable

from atap.errors import ConfigError
from atap.grasping.gripper import HANDS, PandaHandGeometry
from atap.grasping.types import GraspGenerator


def _make_antipodal(hand: PandaHandGeometry, **cfg: Any) -> GraspGenerator:
    from atap.grasping.antipodal import AntipodalGraspGenerator
    from atap.grasping.config import AntipodalConfig

    return AntipodalGraspGenerator(AntipodalConfig.from_dict(cfg), hand)


def _make_single_view(hand: PandaHandGeometry, **cfg: Any) -> GraspGenerator:
    from atap.grasping.config import SingleViewConfig
    from atap.grasping.single_view import SingleViewGraspGenerator

    return SingleViewGraspGenerator(SingleViewConfig.from_dict(cfg), hand)


def _make_contact_graspnet(hand: PandaHandGeometry, **cfg: Any) -> GraspGenerator:
    from atap.grasping.contact_graspnet import ContactGraspNetConfig, ContactGraspNetGenerator

    return ContactGraspNetGenerator(ContactGraspNetConfig.from_dict(cfg), hand)


#: Registered grasp generators by string id; factories import their heavy dependencies lazily
#: ("contact-graspnet" needs the optional cgn extra: torch, torch_geometric, cgn-pytorch).
GRASP_GENERATORS: dict[str, Callable[..., GraspGenerator]] = {
    "single-view": _make_single_view,
    "antipodal": _make_antipodal,
    "contact-graspnet": _make_contact_graspnet,
}


def make_grasp_generator(kind: str, hand: str = "panda", **cfg: Any) -> GraspGenerator:
    """Build a registered grasp generator by id for the hand model ``hand`` (a name in
    :data:`atap.grasping.gripper.HANDS`), with JSON-able config fields as keywords.

    Raises ConfigError for an unknown id or hand (listing the known ones) or unknown config fields.
    """
    try:
        factory = GRASP_GENERATORS[kind]
    except KeyError:
        raise ConfigError(f"unknown grasp generator {kind!r}; known ids: {sorted(GRASP_GENERATORS)}") from None
    if hand not in HANDS:
        raise ConfigError(f"unknown hand {hand!r}; known hands: {sorted(HANDS)}")
    return factory(HANDS[hand], **cfg)
