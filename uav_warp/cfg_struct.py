"""Warp structs of device constants generated from a configuration dataclass, and struct bundles built by name.

A kernel's constants are declared once, as a tuple of :class:`Param` rows: the struct field, its type and the
dotted config paths it is computed from. :func:`param_struct` makes the ``@wp.struct`` of those fields,
:func:`fill_struct` fills one from a config, and :func:`unmirrored` lists the config's fields that no row reads
and that are not declared as held elsewhere — so a field added to the config cannot be forgotten silently::

    PARAMS = (Param("dt", float, "sim.dt", doc="control period [s]"),
              Param("spawn_z_min", float, "spawn_height", lambda h: h[0]))
    TaskParams = param_struct("TaskParams", PARAMS, __name__)
    p = fill_struct(TaskParams, PARAMS, cfg)

:func:`bundle` fills any ``@wp.struct`` from keyword arguments, checking that none of its fields is left out.
"""

from __future__ import annotations

import dataclasses
import functools
import typing
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass
from typing import Any

import warp as wp


@dataclass(frozen=True)
class Param:
    """One field of a generated struct: ``name`` of type ``dtype`` (``float`` or ``int``: float32 / int32 on the
    device) is ``derive(*values of sources)``, or the one source's value when ``derive`` is None. A source is a dotted
    path into the config (``"soft_landing.rest_bonus"``); a path to a nested dataclass reads the whole of it."""

    name: str
    dtype: type
    source: str | tuple[str, ...]
    derive: Callable[..., Any] | None = None
    doc: str = ""

    @property
    def sources(self) -> tuple[str, ...]:
        return (self.source,) if isinstance(self.source, str) else tuple(self.source)


def param_struct(name: str, params: Iterable[Param], module: str, doc: str = ""):
    """A ``@wp.struct`` class ``name`` (defined in ``module``) with one field per row of ``params``, in order."""
    params = tuple(params)
    names = [p.name for p in params]
    if len(set(names)) != len(names):
        raise ValueError(f"{name}: duplicate fields {sorted({n for n in names if names.count(n) > 1})}")
    for p in params:
        if p.dtype not in (float, int):
            raise TypeError(f"{name}.{p.name}: dtype must be float or int (got {p.dtype!r})")
    lines = [f"    {p.name} ({p.dtype.__name__}, from {', '.join(p.sources)}): {p.doc}".rstrip(": ") for p in params]
    body = {"__annotations__": {p.name: p.dtype for p in params}, "__module__": module, "__qualname__": name,
            "__doc__": (doc + "\n\nFields:\n\n" + "\n".join(lines)).strip()}
    return wp.struct(type(name, (), body))


def bundle(struct, optional: Iterable[str] = (), **fields):
    """An instance of the ``@wp.struct`` class ``struct`` with its fields set from ``fields``: every field must be
    given (``optional`` ones may be left out, e.g. an array that is not allocated), and no other; ``TypeError``
    names the difference."""
    names = set(struct.vars)
    missing = sorted(names - set(fields) - set(optional))
    unknown = sorted(set(fields) - names)
    if missing or unknown:
        raise TypeError(f"{struct.key}: " + "; ".join(filter(None, [missing and f"missing fields {missing}",
                                                                   unknown and f"unknown fields {unknown}"])))
    s = struct()
    for k, v in fields.items():
        setattr(s, k, v)
    return s


def config_value(cfg, path: str):
    """The value at the dotted ``path`` of the dataclass instance ``cfg``."""
    return functools.reduce(getattr, path.split("."), cfg)


def fill_struct(struct, params: Iterable[Param], cfg):
    """An instance of ``struct`` (made by :func:`param_struct` from ``params``) with every field computed from
    the config ``cfg``."""
    s = struct()
    for p in params:
        values = [config_value(cfg, path) for path in p.sources]
        setattr(s, p.name, p.dtype(p.derive(*values) if p.derive is not None else values[0]))
    return s


def config_paths(cls, prefix: str = "") -> list[str]:
    """Dotted paths of every leaf field of the dataclass ``cls`` (nested dataclass fields are walked into)."""
    hints = typing.get_type_hints(cls)
    out = []
    for f in dataclasses.fields(cls):
        path = prefix + f.name
        if dataclasses.is_dataclass(hints[f.name]):
            out += config_paths(hints[f.name], path + ".")
        else:
            out.append(path)
    return out


def unmirrored(cfg_cls, params: Iterable[Param], elsewhere: Mapping[str, str]) -> list[str]:
    """Leaf fields of ``cfg_cls`` that no row of ``params`` reads and that are not under a path of ``elsewhere``
    (path -> where that part of the config goes instead: another struct, the host)."""
    read = {s for p in params for s in p.sources}
    covered = read | set(elsewhere)

    def is_covered(path: str) -> bool:
        parts = path.split(".")
        return any(".".join(parts[:i]) in covered for i in range(1, len(parts) + 1))

    return [path for path in config_paths(cfg_cls) if not is_covered(path)]


def unknown_paths(cfg_cls, params: Iterable[Param], elsewhere: Iterable[str] = ()) -> list[str]:
    """Sources of ``params`` and paths of ``elsewhere`` that name no field (nor nested dataclass) of ``cfg_cls``."""
    leaves = config_paths(cfg_cls)
    known = {".".join(leaf.split(".")[:i]) for leaf in leaves for i in range(1, leaf.count(".") + 2)}
    named = [s for p in params for s in p.sources] + list(elsewhere)
    return sorted({path for path in named if path not in known})


def check_mirror(name: str, cfg_cls, params: Iterable[Param], elsewhere: Mapping[str, str]) -> None:
    """``RuntimeError`` naming every field of ``cfg_cls`` that the struct ``name`` neither mirrors nor declares in
    ``elsewhere``, and every path it names that ``cfg_cls`` lacks."""
    params = tuple(params)
    missing = unmirrored(cfg_cls, params, elsewhere)
    unknown = unknown_paths(cfg_cls, params, elsewhere)
    if missing or unknown:
        raise RuntimeError(f"{name} does not mirror {cfg_cls.__name__}: "
                           + "; ".join(filter(None, [
                               missing and f"fields neither read nor declared elsewhere: {', '.join(missing)}",
                               unknown and f"paths that are no field: {', '.join(unknown)}"])))


__all__ = ["Param", "bundle", "check_mirror", "config_paths", "config_value", "fill_struct", "param_struct",
           "unknown_paths", "unmirrored"]
