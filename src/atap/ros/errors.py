"""Typed errors of the bag replay; all are :class:`atap.errors.AtapError` (``atap`` exits 2 with the message)."""

from __future__ import annotations

from atap.errors import ConfigError, InvalidObservationError


class BagError(ConfigError):
    """A bag cannot be replayed as asked: unreadable, or no synchronized frame in it."""


class CorruptBagError(BagError):
    """The bag file is damaged: truncated (e.g. the recorder was killed), not a bag at all, or a message in it
    does not deserialize; the message says what ``rosbags`` reported."""


class BagSyncError(BagError):
    """No colour + depth (+ masks) set synchronizes within the tolerance. ``closest``: the smallest spread (s) of
    a colour image's stamp and its nearest depth (and masks) stamps in the bag; ``tolerance``: the one used (s)."""

    def __init__(self, message: str, closest: float | None = None, tolerance: float | None = None):
        super().__init__(message)
        self.closest, self.tolerance = closest, tolerance


class BagTopicError(BagError):
    """A topic the replay needs is missing from the bag or has the wrong type; the message lists the bag's topics."""


class UnsupportedEncodingError(InvalidObservationError):
    """An image's encoding or compressed format is not one atap decodes; the message lists those it does."""


class TransformError(InvalidObservationError):
    """No chain of /tf + /tf_static transforms joins the two frames asked for; the message names them."""


class TransformExtrapolationError(TransformError):
    """A chain exists but one of its dynamic transforms is not known at the time asked for (outside its samples)."""
