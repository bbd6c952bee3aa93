"""Shared pieces of the command-line programs: one-line errors, ``KEY=VALUE`` overrides, devices."""

from __future__ import annotations

import argparse
import ast
import json
import os
import shutil
import sys
import tempfile
from typing import Any, NoReturn


class ShowDefaults:
    """Help-formatter mixin: an option whose help text does not state its default gets ``(default: VALUE)`` appended
    (not for options without a default: None, False, an empty string or list, or a required option)."""

    def _get_help_string(self, action: argparse.Action) -> str | None:
        text = action.help or ""
        unset = action.default in (None, False, "", [], argparse.SUPPRESS) or action.required
        if not text or unset or "default" in text:
            return action.help
        return f"{text} (default: %(default)s)"


class CliParser(argparse.ArgumentParser):
    """``argparse`` with a one-line error (``prog: error: message``, exit status 2) instead of usage + error,
    every option's default in ``--help`` (:class:`ShowDefaults`), and ``--verbose`` on every tool: without it Warp's
    banner and module-load lines are off (:mod:`rl.console`)."""

    def __init__(self, *args, **kwargs) -> None:
        fmt = kwargs.get("formatter_class", argparse.HelpFormatter)
        kwargs["formatter_class"] = type(f"ShowDefaults{fmt.__name__}", (ShowDefaults, fmt), {})
        super().__init__(*args, **kwargs)
        self._outputs: list[tuple[str, str, str]] = []
        self.add_argument("--verbose", action="store_true",
                          help="print Warp's banner and kernel loads, rsl_rl's model printouts and its full "
                               "per-iteration block (default: one line per training iteration)")

    def add_output(self, *flags: str, kind: str = "dir", **kwargs):
        """An output-path option (``kind``: ``"dir"`` or ``"file"``), checked as soon as the arguments are parsed
        (:meth:`check_output`), before any env is built or any trial runs."""
        action = self.add_argument(*flags, **kwargs)
        self._outputs.append((action.dest, flags[0], kind))
        return action

    def parse_known_args(self, args=None, namespace=None):
        ns, rest = super().parse_known_args(args, namespace)
        from rl.console import set_warp_verbosity

        set_warp_verbosity(bool(getattr(ns, "verbose", False)))
        from uav_warp.rng import check_seed

        for dest in ("seed", "eval_seed"):  # one seed rule for every tool
            if getattr(ns, dest, None) is not None:
                try:
                    check_seed(getattr(ns, dest), f"--{dest}")
                except ValueError as e:
                    self.error(str(e))
        for dest, flag, kind in self._outputs:
            if getattr(ns, dest, None):
                self.check_output(getattr(ns, dest), flag, kind)
        return ns, rest

    def check_output(self, path: str, option: str, kind: str = "dir") -> None:
        """Exit (one line naming ``option``) unless ``path`` can be written as a directory (``kind="dir"``) or a file:
        not the other kind where it exists, and the nearest existing folder above it takes a new entry (probed with a
        temporary folder, removed at once; nothing is created for ``path`` itself)."""
        p = os.path.abspath(path)
        if kind == "dir" and os.path.exists(p) and not os.path.isdir(p):
            self.error(f"{option} {path}: exists and is not a directory")
        if kind == "file":
            if os.path.isdir(p):
                self.error(f"{option} {path}: is a directory; expected a file path")
            p = os.path.dirname(p)
        while not os.path.exists(p):
            p = os.path.dirname(p)
        if not os.path.isdir(p):
            self.error(f"{option} {path}: {p} is not a directory")
        try:
            shutil.rmtree(tempfile.mkdtemp(prefix=".uav-warp-probe-", dir=p))
        except OSError as e:
            self.error(f"{option} {path}: cannot write under {p} ({e.strerror or e})")

    def error(self, message: str) -> NoReturn:
        self.exit(2, f"{self.prog}: error: {message} (see --help)\n")


def parse_value(text: str) -> Any:
    """``KEY=VALUE`` value: JSON, else a Python literal, else the string itself."""
    for parse in (json.loads, ast.literal_eval):
        try:
            return parse(text)
        except (ValueError, SyntaxError, TypeError, MemoryError, RecursionError):
            continue
    return text


def parse_overrides(items: list[str], option: str, parser: argparse.ArgumentParser) -> dict[str, Any]:
    """``["a.b=1", "c=x"]`` -> ``{"a": {"b": 1}, "c": "x"}``; a malformed item exits naming ``option``."""
    out: dict[str, Any] = {}
    for item in items:
        key, sep, text = item.partition("=")
        if not sep or not key or any(not p for p in key.split(".")):
            parser.error(f"{option}: expected KEY=VALUE (dotted keys for nested options), got {item!r}")
        parts = key.split(".")
        node = out
        for part in parts[:-1]:
            node = node.setdefault(part, {})
            if not isinstance(node, dict):
                parser.error(f"{option}: {key!r} conflicts with another override")
        if isinstance(node.get(parts[-1]), dict):
            parser.error(f"{option}: {key!r} conflicts with another override")
        node[parts[-1]] = parse_value(text)
    return out


def parse_eval_overrides(items: list[str], parser: argparse.ArgumentParser, owner: str,
                         extra: dict[str, Any] | None = None) -> dict[str, Any]:
    """``--env`` of an evaluation program: :func:`parse_overrides`, refusing the fields the evaluation sets itself
    (``rl.evaluate.EVAL_FIELDS``; ``owner`` says who sets them), plus ``extra``, checked against ``LandingEnvCfg``;
    a bad item exits naming ``--env``."""
    from rl.evaluate import EVAL_FIELDS

    overrides = parse_overrides(items, "--env", parser)
    fixed = sorted(set(overrides) & set(EVAL_FIELDS))
    if fixed:
        parser.error(f"--env {', '.join(fixed)}: set by {owner}")
    overrides.update(extra or {})
    return check_env_overrides(overrides, "--env", parser)


def typed_values(overrides: dict[str, Any], config: dict[str, Any]) -> dict[str, Any]:
    """``overrides``' keys with the values ``config`` (the ``to_dict()`` of the config they were applied to) holds for
    them: each value as its field's type made it (``800`` -> ``800.0`` for a float field)."""
    return {k: typed_values(v, config[k]) if isinstance(v, dict) and isinstance(config.get(k), dict) else config[k]
            for k, v in overrides.items()}


def check_env_overrides(overrides: dict[str, Any], option: str, parser: argparse.ArgumentParser) -> dict[str, Any]:
    """``overrides`` with typed values (:func:`typed_values`) if they make a valid ``LandingEnvCfg`` (names, types
    and ranges), else exit naming ``option``."""
    from tasks import LandingEnvCfg
    from uav_warp.config import apply_overrides

    try:
        cfg = apply_overrides(LandingEnvCfg(), overrides)
        cfg.validate()
    except ValueError as e:
        parser.error(f"{option} {e}")
    return typed_values(overrides, cfg.to_dict())


def resolve_device(device: str, option: str = "--device") -> str:
    """``auto`` -> ``cuda:0`` if CUDA is available else ``cpu``; an explicit device is checked (``ValueError``
    naming ``option`` and the visible devices)."""
    import torch

    if device == "auto":
        return "cuda:0" if torch.cuda.is_available() else "cpu"
    try:
        dev = torch.device(device)
    except (RuntimeError, ValueError):
        raise ValueError(f"{option} {device!r} is not a device; use cpu, cuda, cuda:<index> or auto") from None
    if dev.type not in ("cpu", "cuda"):
        raise ValueError(f"{option} {device!r}: only cpu and cuda devices are supported")
    if dev.type == "cuda":
        count = torch.cuda.device_count() if torch.cuda.is_available() else 0
        if count == 0:
            raise ValueError(f"{option} {device!r}: CUDA is not available on this machine (use cpu)")
        if dev.index is not None and dev.index >= count:
            visible = ", ".join(f"cuda:{i}" for i in range(count))
            raise ValueError(f"{option} {device!r}: no such CUDA device; visible: {visible}")
        if dev.index is None:
            return "cuda:0"
    return device


def int_list(text: str, option: str) -> list[int]:
    """Comma-separated positive integers (``ValueError`` naming ``option``)."""
    try:
        values = [int(x) for x in text.split(",") if x.strip()]
    except ValueError:
        raise ValueError(f"{option} must be comma-separated integers (got {text!r})") from None
    if not values or min(values) < 1:
        raise ValueError(f"{option} must list integers >= 1 (got {text!r})")
    return values


def run(main, argv=None) -> None:
    """Console-script wrapper: exit with ``main``'s status (an int; any other return value, e.g. a result dict,
    is success)."""
    status = main(argv)
    sys.exit(status if isinstance(status, int) else 0)
