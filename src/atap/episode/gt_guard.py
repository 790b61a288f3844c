"""Ground-truth isolation at run time: the simulator handles a non-oracle method is built with.

``run_session_in_world`` hands a non-oracle method's builder guarded stand-ins for the World and the
Scene instead of the real ones. The session itself only ever receives :class:`atap.observation.Observation`
frames, whose simulator side channel is the label image (segmentation + category names) that the
``sim`` mask provider may read. Any other read of a guarded handle raises
:class:`atap.errors.GroundTruthAccessError` naming the attribute. The oracle bounds
(``ORACLE_METHODS``) get the real handles; that is their declared GT access.
"""

from __future__ import annotations

from atap.errors import GroundTruthAccessError

#: Scene attributes a non-oracle builder may read: the seed (random-nbv seeds its rng with it).
SCENE_ALLOWED = frozenset({"seed"})


class GroundTruthGuard:
    """Stands in for a simulator handle; attributes outside ``allowed`` raise GroundTruthAccessError."""

    __slots__ = ("_target", "_name", "_allowed", "_method")

    def __init__(self, target, name: str, method: str, allowed=frozenset()):
        object.__setattr__(self, "_target", target)
        object.__setattr__(self, "_name", name)
        object.__setattr__(self, "_method", method)
        object.__setattr__(self, "_allowed", frozenset(allowed))

    def __getattribute__(self, attr: str):
        get = object.__getattribute__
        if attr in get(self, "_allowed"):
            return getattr(get(self, "_target"), attr)
        if attr.startswith("__") and attr.endswith("__"):      # the guard's own protocol (repr, class, ...)
            return get(self, attr)
        raise GroundTruthAccessError(                          # the wrapped handle's slots included
            f"method {get(self, '_method')!r} read {get(self, '_name')}.{attr}: non-oracle methods see only the "
            f"observations (RGB-D, camera pose, label image); read ground truth only in evaluation or in a method "
            f"listed in atap.episode.methods.ORACLE_METHODS")

    def __setattr__(self, attr: str, value) -> None:
        get = object.__getattribute__
        raise GroundTruthAccessError(f"method {get(self, '_method')!r} tried to set {get(self, '_name')}.{attr}")


def guarded(world, scene, method: str) -> tuple[GroundTruthGuard, GroundTruthGuard]:
    """(world, scene) stand-ins for a non-oracle ``method``'s builder."""
    return (GroundTruthGuard(world, "world", method),
            GroundTruthGuard(scene, "scene", method, SCENE_ALLOWED))
