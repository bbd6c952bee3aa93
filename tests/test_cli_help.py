"""``--help`` of every program: built from light modules only (no torch, warp or newton imported), every default shown,
and the light name tables equal to the objects they name."""

from __future__ import annotations

import argparse
import importlib
import json
import subprocess
import sys

import pytest

CLIS = ("train", "play", "export_policy", "export_usd", "robustness", "soak", "tables", "benchmark",
        "pick_checkpoint")
"""Modules of :mod:`rl.cli`, one per ``uav-warp-*`` console script."""

HEAVY = ("torch", "warp", "newton")

_HELP = """
import json, sys
sys.argv = ["x", "--help"]
from rl.cli.{cli} import main
try:
    main()
    status = None
except SystemExit as e:
    status = e.code
json.dump({{"status": status, "heavy": [m for m in {heavy!r} if m in sys.modules]}}, sys.stderr)
"""


def test_every_console_script_has_a_cli_module():
    from pathlib import Path

    tomllib = pytest.importorskip("tomllib")

    scripts = tomllib.loads((Path(__file__).parents[1] / "pyproject.toml").read_text())["project"]["scripts"]
    assert sorted(v.split(":")[0].removeprefix("rl.cli.") for v in scripts.values()) == sorted(CLIS)


@pytest.mark.parametrize("cli", CLIS)
def test_help_imports_no_torch_or_warp(cli):
    proc = subprocess.run([sys.executable, "-c", _HELP.format(cli=cli, heavy=HEAVY)], capture_output=True,
                          text=True, timeout=120)
    out = json.loads(proc.stderr.strip().splitlines()[-1])
    assert out["status"] == 0 and proc.stdout.startswith("usage: uav-warp-"), proc.stdout + proc.stderr
    assert out["heavy"] == [], f"rl.cli.{cli} --help imported {out['heavy']}"


def _has_default(action: argparse.Action) -> bool:
    return not (action.default in (None, False, "", [], argparse.SUPPRESS) or action.required)


@pytest.mark.parametrize("cli", CLIS)
def test_help_shows_every_default(cli):
    parser = importlib.import_module(f"rl.cli.{cli}").build_parser()
    formatter = parser._get_formatter()
    for action in parser._actions:
        if isinstance(action, argparse._HelpAction) or not _has_default(action):
            continue
        text = formatter._expand_help(action) if action.help else ""
        assert "default" in text, f"{parser.prog} {action.option_strings[0]}: default {action.default!r} not shown"


def test_name_tables_match_what_they_name():
    from rl.evaluate import CONTROLLERS
    from rl.names import CONTROLLER_NAMES
    from tasks.landing import TASKS
    from tasks.names import SOAK_SCENARIOS, TASK_NAMES
    from tasks.soak import DEFAULT_SCENARIOS

    assert tuple(CONTROLLERS) == CONTROLLER_NAMES
    assert tuple(TASKS) == TASK_NAMES
    assert DEFAULT_SCENARIOS == SOAK_SCENARIOS


def test_config_dataclasses_keep_their_old_import_paths():
    from rl import curriculum, curriculum_cfg, imitation, imitation_cfg, periodic_eval, periodic_eval_cfg, selection

    assert imitation.ImitationCfg is imitation_cfg.ImitationCfg
    assert imitation.imitation_cfg is imitation_cfg.imitation_cfg
    assert periodic_eval.EvalCfg is periodic_eval_cfg.EvalCfg
    assert curriculum.CurriculumCfg is curriculum_cfg.CurriculumCfg
    assert curriculum.CurriculumStage is curriculum_cfg.CurriculumStage
    assert selection.METRICS == ("successes", "safe_landings")
