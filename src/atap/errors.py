"""Typed errors. Each message says what was wrong and what to do about it."""


class AtapError(Exception):
    """Base class of every error atap raises on purpose."""


class ConfigError(AtapError, ValueError):
    """A configuration value is missing, of the wrong type or out of range."""


class InvalidObservationError(AtapError, ValueError):
    """An observation is malformed (shapes, dtypes, NaN poses, all-invalid depth)."""


class EmptyMaskError(InvalidObservationError):
    """A mask selects no (or too few) valid depth pixels."""


class UnknownInstructionError(AtapError, ValueError):
    """An instruction maps to no known task."""


class UnreachableViewError(AtapError):
    """The robot cannot reach a requested camera pose."""


class ObjectSpecError(AtapError, ValueError):
    """A user object specification (YAML) is invalid."""


class PerceptionError(AtapError):
    """A perception stage could not produce a result from the given data."""


class GroundTruthAccessError(AtapError, PermissionError):
    """A non-oracle method read simulator ground truth (poses, meshes, body ids) it must not see."""


class MissingDependencyError(AtapError, ImportError):
    """An optional dependency a requested feature needs is not installed; the message names the extra."""
