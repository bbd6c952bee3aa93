"""Typed overrides of configuration dataclasses.

``apply_overrides(cfg, {"sim": {"solver": "mujoco"}, "spawn_radius": 2.0})`` returns a copy of the dataclass
``cfg`` with the given fields replaced; nested dataclass fields take a dict of their own fields (or an
instance). Every value is checked against the field's annotation, and a wrong key or type raises
:class:`ConfigError` naming the dotted key, the expected type and the value, e.g.
``spawn_radius: expected float, got 'big' (str)``. Ranges are the dataclasses' own ``validate()`` business.
"""

from __future__ import annotations

import dataclasses
import types
import typing
from typing import Any


class ConfigError(ValueError):
    """A configuration key that does not exist or a value of the wrong type."""


def _type_name(tp) -> str:
    origin = typing.get_origin(tp)
    if origin in (typing.Union, types.UnionType):
        return " or ".join(_type_name(a) for a in typing.get_args(tp))
    if origin is tuple:
        args = typing.get_args(tp)
        if len(args) == 2 and args[1] is Ellipsis:
            return f"a list of {_type_name(args[0])}"
        return f"a list of {len(args)} ({', '.join(_type_name(a) for a in args)})"
    if origin is list:
        (arg,) = typing.get_args(tp) or (Any,)
        return f"a list of {_type_name(arg)}"
    if origin is dict:
        return "a dict"
    if tp is type(None):
        return "None"
    if dataclasses.is_dataclass(tp):
        return f"{tp.__name__} (a dict of its fields)"
    return getattr(tp, "__name__", str(tp))


def _fail(key: str, tp, value) -> ConfigError:
    return ConfigError(f"{key}: expected {_type_name(tp)}, got {value!r} ({type(value).__name__})")


def coerce(key: str, tp, value, current=None):
    """``value`` checked against (and converted to) the annotation ``tp``; ``current`` is the present value of
    a nested dataclass field, onto which a dict is applied."""
    origin = typing.get_origin(tp)
    if origin in (typing.Union, types.UnionType):
        args = typing.get_args(tp)
        if value is None and type(None) in args:
            return None
        for a in args:
            if a is type(None):
                continue
            try:
                return coerce(key, a, value, current)
            except ConfigError:
                continue
        raise _fail(key, tp, value)
    if dataclasses.is_dataclass(tp):
        if isinstance(value, tp):
            return value
        if isinstance(value, dict):
            return apply_overrides(current if isinstance(current, tp) else tp(), value, prefix=f"{key}.")
        raise _fail(key, tp, value)
    if origin is tuple:
        args = typing.get_args(tp)
        if not isinstance(value, (list, tuple)):
            raise _fail(key, tp, value)
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(coerce(f"{key}[{i}]", args[0], v) for i, v in enumerate(value))
        if len(value) != len(args):
            raise _fail(key, tp, value)
        return tuple(coerce(f"{key}[{i}]", a, v) for i, (a, v) in enumerate(zip(args, value)))
    if origin is list:
        (arg,) = typing.get_args(tp) or (Any,)
        if not isinstance(value, (list, tuple)):
            raise _fail(key, tp, value)
        return [coerce(f"{key}[{i}]", arg, v) for i, v in enumerate(value)]
    if origin is dict:
        karg, varg = typing.get_args(tp) or (Any, Any)
        if not isinstance(value, dict):
            raise _fail(key, tp, value)
        return {coerce(f"{key} key", karg, k): coerce(f"{key}.{k}", varg, v) for k, v in value.items()}
    if tp is bool:
        if isinstance(value, bool):
            return value
        raise _fail(key, tp, value)
    if tp is int:
        if isinstance(value, int) and not isinstance(value, bool):
            return value
        raise _fail(key, tp, value)
    if tp is float:
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            return float(value)
        raise _fail(key, tp, value)
    if tp is str:
        if isinstance(value, str):
            return value
        raise _fail(key, tp, value)
    if tp is Any:
        return value
    if isinstance(tp, type) and not isinstance(value, tp):
        raise _fail(key, tp, value)
    return value


def apply_overrides(cfg, overrides: dict[str, Any], prefix: str = ""):
    """A copy of the dataclass instance ``cfg`` with ``overrides`` applied (see the module docstring)."""
    cls = type(cfg)
    hints = typing.get_type_hints(cls)
    names = [f.name for f in dataclasses.fields(cls) if f.init]
    changes = {}
    for key, value in overrides.items():
        if key not in names:
            raise ConfigError(f"unknown {cls.__name__} option '{prefix}{key}'; valid: {', '.join(names)}")
        changes[key] = coerce(f"{prefix}{key}", hints[key], value, getattr(cfg, key))
    return dataclasses.replace(cfg, **changes)


__all__ = ["ConfigError", "apply_overrides", "coerce"]
