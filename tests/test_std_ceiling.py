"""The action-std ceiling over the learning iterations (``--agent std_ceiling``, rl/std_ceiling.py): its
piecewise-linear values, its errors, and a run's actor held under it (and not before its first point)."""

from __future__ import annotations

import math

import pytest
import torch

from helpers import tiny_runner, tiny_train
from rl.checkpoint import read_checkpoint_file
from rl.configs import make_agent_cfg
from rl.std_ceiling import StdCeiling, ceiling_at, check_std_ceiling


def _std(actor) -> float:
    """The largest std the actor's distribution will sample with (its parameter, as the next update reads it)."""
    d = actor.distribution
    return float((torch.exp(d.log_std_param) if d.std_type == "log" else d.std_param).detach().max())


def test_ceiling_is_none_before_the_first_point_linear_between_and_flat_after():
    pts = [(200, 2.0), (400, 0.6)]
    assert ceiling_at(pts, 0) is None and ceiling_at(pts, 199) is None
    assert ceiling_at(pts, 200) == 2.0
    assert math.isclose(ceiling_at(pts, 300), 1.3) and math.isclose(ceiling_at(pts, 350), 0.95)
    assert ceiling_at(pts, 400) == 0.6 and ceiling_at(pts, 10_000) == 0.6
    three = [(0, 1.0), (10, 0.5), (20, 0.5)]
    assert math.isclose(ceiling_at(three, 5), 0.75) and ceiling_at(three, 15) == 0.5


@pytest.mark.parametrize("points, words", [
    ([], "at least one point"),
    ([(10, 0.5), (10, 0.4)], "strictly increasing"),
    ([(-1, 0.5)], "ints >= 0"),
    ([(5, 0.0)], "finite number > 0"),
    ([(5, float("inf"))], "finite number > 0"),
])
def test_bad_ceilings_name_the_key(points, words):
    with pytest.raises(ValueError, match=f"std_ceiling: .*{words}"):
        check_std_ceiling(points)
    with pytest.raises(ValueError, match="std_ceiling"):
        make_agent_cfg("rpo_full", std_ceiling=points)


def test_the_key_is_emitted_only_when_set():
    assert "std_ceiling" not in make_agent_cfg("rpo_full")
    assert make_agent_cfg("rpo_full", std_ceiling=[[3, 0.2]])["std_ceiling"] == [[3, 0.2]]


def test_a_resumed_run_starts_under_its_iterations_ceiling():
    runner, _, _ = tiny_runner(num_envs=4)
    actor = runner.alg._raw_actor
    assert _std(actor) > 0.4  # the recipe's initial std, 0.5
    StdCeiling(runner.alg, [(10, 0.6), (20, 0.2)], first_update=15, log=lambda m: None)
    assert math.isclose(_std(actor), 0.4, rel_tol=1e-5)  # ceiling_at(15): halfway from 0.6 to 0.2
    # the parameter itself is clamped: a later, higher ceiling does not raise it
    StdCeiling(runner.alg, [(0, 1.5)], first_update=0, log=lambda m: None)
    assert math.isclose(_std(actor), 0.4, rel_tol=1e-5)


def test_a_training_run_holds_the_std_under_the_ceiling_from_its_first_point(tmp_path):
    # rpo's std grows in these first iterations (RPO's shifted-mean fit); a ceiling from iteration 2 on stops it
    free, free_runner = tiny_train(tmp_path / "free", 4, algo="rpo_full")
    held, held_runner = tiny_train(tmp_path / "held", 4, algo="rpo_full", agent=["std_ceiling=[[2,0.45]]"])
    assert _std(held_runner.alg._raw_actor) <= 0.45 + 1e-6
    assert _std(free_runner.alg._raw_actor) > 0.45
    stored = read_checkpoint_file(str(tmp_path / "held" / "policy_small.pt"))
    assert stored["agent_cfg"]["std_ceiling"] == [[2, 0.45]]
