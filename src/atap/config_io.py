"""One dict round trip for every config dataclass, and ``section.field=value`` overrides.

Each config of atap is a frozen dataclass that inherits :class:`DictConfig` and validates itself in
``__post_init__`` (``ConfigError`` naming the field and what to use). Its defaults live in its
fields only: the kernels it configures take the values as required arguments.

    cfg = RankingConfig.from_dict({"sigma_c": 0.04})     # missing keys take the field defaults
    cfg.to_dict()                                         # JSON-able, nested sections included
    apply_overrides(cfg.to_dict(), ["sigma_n=0.02"])      # the dict with the override applied
"""

from __future__ import annotations

import copy
import functools
import hashlib
import json
import types
import typing
from dataclasses import fields
from typing import Any

import yaml

from atap.errors import ConfigError


def _section_type(f) -> type | None:
    """The DictConfig class of a nested section field (its default factory), else None."""
    factory = f.default_factory
    return factory if isinstance(factory, type) and issubclass(factory, DictConfig) else None


class DictConfig:
    """Mixin of the config dataclasses: ``to_dict`` / ``from_dict`` with unknown-key errors."""

    def to_dict(self) -> dict:
        """JSON-able dict of every field (nested sections by their own ``to_dict``)."""
        out = {}
        for f in fields(self):  # type: ignore[arg-type]
            value = getattr(self, f.name)
            out[f.name] = value.to_dict() if isinstance(value, DictConfig) else copy.deepcopy(value)
        return out

    @classmethod
    def from_dict(cls, d: dict | None):
        """Build from a dict: unknown keys raise ConfigError listing the valid ones; missing keys take
        the defaults; nested sections are built from their dicts; JSON lists become tuples."""
        if d is None:
            d = {}
        if not isinstance(d, dict):
            raise ConfigError(f"{cls.__name__}.from_dict expects a dict, got {type(d).__name__}")
        known = {f.name: f for f in fields(cls)}  # type: ignore[arg-type]
        unknown = sorted(set(d) - set(known))
        if unknown:
            raise ConfigError(f"{cls.__name__}: unknown keys {unknown}; valid keys: {sorted(known)}")
        kw: dict[str, Any] = {}
        hints = _type_hints(cls)
        for name, value in d.items():
            section = _section_type(known[name])
            if section is not None and not isinstance(value, section):
                kw[name] = section.from_dict(value)
            else:
                kw[name] = _scalar(cls.__name__, name, hints.get(name), tuple(value) if isinstance(value, list) else value)
        return cls(**kw)


_SCALARS = (bool, int, float, str)
_type_hints = functools.cache(typing.get_type_hints)   #: field types per config class, resolved once


def _scalar(owner: str, name: str, hint, value):
    """``value`` checked against a scalar field type (bool, int, float, str, or one of them | None):
    a bool is no number, an int is a float, a numeric string such as YAML's ``1e-3`` becomes a float.
    Other field types pass unchanged (their ``__post_init__`` checks them). Raises ConfigError."""
    allowed = typing.get_args(hint) if isinstance(hint, types.UnionType) else (hint,)
    if value is None and type(None) in allowed:
        return value
    kinds = [t for t in allowed if t in _SCALARS]
    if not kinds or len(kinds) != len([t for t in allowed if t is not type(None)]):
        return value
    if isinstance(value, bool):
        ok = bool in kinds
    elif isinstance(value, int):
        ok = int in kinds or float in kinds
    elif isinstance(value, float):
        ok = float in kinds
    elif isinstance(value, str) and str not in kinds and float in kinds:
        try:
            return float(value)
        except ValueError:
            ok = False
    else:
        ok = isinstance(value, str) and str in kinds
    if not ok:
        want = " or ".join(t.__name__ for t in kinds) + (" or null" if type(None) in allowed else "")
        raise ConfigError(f"{owner}.{name}={value!r} ({type(value).__name__}): must be {want}")
    return value


def apply_overrides(d: dict, overrides: list[str] | None) -> dict:
    """A copy of the nested config dict ``d`` with ``section.field=value`` (or ``field=value``)
    overrides applied; values are parsed as YAML. Unknown sections / fields raise ConfigError."""
    d = copy.deepcopy(d)
    for item in overrides or []:
        if "=" not in item:
            raise ConfigError(f"override {item!r} must look like section.field=value, e.g. planner.T=3")
        key, raw = item.split("=", 1)
        try:
            value = yaml.safe_load(raw)
        except yaml.YAMLError as e:
            raise ConfigError(f"override {item!r}: the value is not valid YAML ({type(e).__name__}); quote strings "
                              "and close brackets, e.g. planner.T=3 or grasp_generator=single-view") from None
        *path, last = key.strip().split(".")
        node = d
        for p in path:
            if not isinstance(node, dict) or p not in node:
                raise ConfigError(f"override {item!r}: unknown section {p!r}; known: {sorted(d)}")
            node = node[p]
        if not isinstance(node, dict) or last not in node:
            known = sorted(node) if isinstance(node, dict) else []
            raise ConfigError(f"override {item!r}: unknown field {last!r}; known: {known}")
        node[last] = value
    return d


def dict_hash(d: dict) -> str:
    """Short stable hash (10 hex) of a JSON-able dict (key order does not matter)."""
    return hashlib.sha1(json.dumps(d, sort_keys=True, default=str).encode()).hexdigest()[:10]


def read_yaml_mapping(path: str) -> dict:
    """The mapping of sections in the YAML config file ``path`` (ConfigError when unreadable or not
    a mapping)."""
    try:
        with open(path) as f:
            data = yaml.safe_load(f) or {}
    except OSError as e:
        raise ConfigError(f"cannot read config file {path!r}: {e}") from e
    if not isinstance(data, dict):
        raise ConfigError(f"config file {path!r} must hold a mapping of sections, got {type(data).__name__}")
    return data
