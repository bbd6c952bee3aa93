"""Validations that queue their steps on the device: the done envs' recurrent states zeroed by a masked fill,
trials recorded without a host read per step, and a background worker that builds its envs before the first policy
comes."""

from __future__ import annotations

import json
import os
import queue

import pytest
import torch

from rl import evaluate as rl_evaluate
from rl.checkpoint import env_cfg_dict, load_checkpoint
from rl.curriculum import Curriculum, CurriculumCfg, CurriculumStage, env_cfg_after_update
from rl.eval_worker import serve
from rl.hidden_state import zero_done_states
from rl.periodic_eval import EvalCfg, PeriodicEvaluator
from tasks.evaluation import run_trials

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
ROBUST = os.path.join(ROOT, "checkpoints", "rpo_full_robust.pt")
EPISODE_S = 8.0

pytestmark = pytest.mark.usefixtures("single_torch_thread")


def _controller_and_env(num_envs: int = 6, seed: int = 11):
    ckpt = load_checkpoint(ROBUST, map_location="cpu")
    overrides = rl_evaluate.stored_env_overrides(ckpt["env_cfg"], {"episode_length_s": EPISODE_S}, log=lambda m: None)
    env = rl_evaluate.trial_env("flicker_0.3", num_envs, seed, "cpu", overrides)
    return rl_evaluate.CONTROLLERS["policy"](env, ckpt, "cpu"), env


def test_the_masked_reset_zeroes_what_rsl_rls_reset_does():
    """zero_done_states on an LSTM actor: the done envs' (h, c) zero, the others untouched, exactly as rsl_rl's
    boolean-index reset; None is rsl_rl's full reset; a model without a state is left alone."""
    ctrl, env = _controller_and_env()
    actor = ctrl.actor
    obs = env.get_observations()
    actor(obs)  # a state for every env
    h, c = (t.clone() for t in actor.get_hidden_state())
    assert h.abs().sum() > 0 and c.abs().sum() > 0
    dones = torch.tensor([1, 0, 0, 1, 0, 1], dtype=torch.float32)
    zero_done_states(actor, dones)
    ours = tuple(t.clone() for t in actor.get_hidden_state())
    actor.rnn.hidden_state = (h.clone(), c.clone())
    actor.reset(dones)  # rsl_rl's own
    for mine, theirs, before in zip(ours, actor.get_hidden_state(), (h, c)):
        assert torch.equal(mine, theirs)
        assert torch.equal(mine[:, dones == 0], before[:, dones == 0]) and not mine[:, dones == 1].any()
    zero_done_states(actor, None)
    assert actor.get_hidden_state() is None
    zero_done_states(actor, dones)  # no state yet: nothing to zero
    mlp = type("MLP", (), {"get_hidden_state": lambda self: None, "reset": lambda self, d=None: None})()
    zero_done_states(mlp, dones)


def test_trials_record_the_same_whichever_check_interval():
    """run_trials reads the count of ended trials every check_every steps; every record (per trial, NaN where
    undefined) is the same as with a read every step, and progress ends at all trials."""
    results, calls = [], []
    for every in (1, 7):
        ctrl, env = _controller_and_env()
        seen = []
        results.append(run_trials(env, ctrl, check_every=every, progress=lambda d, n: seen.append((d, n))))
        calls.append(seen)
    a, b = results
    assert a.keys() == b.keys()
    for key in a:
        assert torch.equal(torch.nan_to_num(a[key], nan=-7.0), torch.nan_to_num(b[key], nan=-7.0)), key
    assert a["finished"].all() and a["landed"].sum() > 0
    for seen in calls:
        assert seen[-1] == (6, 6) and all(x[0] < y[0] for x, y in zip(seen, seen[1:]))
    assert len(calls[1]) <= len(calls[0])
    ctrl, env = _controller_and_env()
    for bad in (0, -1, 1.5, True):
        with pytest.raises(ValueError, match="check_every must be an int >= 1"):
            run_trials(env, ctrl, check_every=bad)


def test_the_predicted_env_config_is_the_one_the_curriculum_makes():
    """env_cfg_after_update(env, cfg, i) is the config the env holds after the update of iteration i of a run with
    that curriculum (Curriculum applies a stage after the update before its iteration), and leaves the env as it
    is."""
    _, env = _controller_and_env()
    cfg = CurriculumCfg(stages=(CurriculumStage(3, {"soft_landing": {"safe_landing_bonus": 800.0}}),))
    before = env_cfg_dict(env)
    predicted = {i: env_cfg_after_update(env, cfg, i) for i in range(4)}
    assert env_cfg_dict(env) == before and env_cfg_after_update(env, None, 2) == before
    curriculum = Curriculum(env, cfg, 0, log=lambda m: None)
    for i in range(4):
        curriculum.on_update_end(None, {})  # the update of iteration i
        assert env_cfg_dict(env) == predicted[i], i
    assert predicted[1] == before and predicted[2]["soft_landing"]["safe_landing_bonus"] == 800.0


def test_the_evaluated_iterations_start_at_first_due():
    ev = PeriodicEvaluator.__new__(PeriodicEvaluator)
    for every, start, nxt, last, first in ((50, 500, 0, 999, 500), (50, 0, 0, 999, 0), (50, 0, 7, 999, 50),
                                           (100, 500, 0, 300, 300), (30, 40, 61, 999, 90)):
        ev.cfg, ev.next_iteration, ev.last_iteration = EvalCfg(every=every, start=start, scenarios=("mdp",)), nxt, last
        assert ev.first_due() == first and ev.due(first)
        assert not any(ev.due(it) for it in range(nxt, first))


def test_the_worker_builds_its_envs_before_the_first_policy(monkeypatch):
    """serve() with the run's env config builds every validation env before it takes a job; the first policy's
    validation then flies on them (no env built again) and reports what a fresh evaluation does."""
    built = []
    make = rl_evaluate.make_env
    monkeypatch.setattr(rl_evaluate, "make_env", lambda **kw: built.append(kw["scenario"]) or make(**kw))
    ckpt = load_checkpoint(ROBUST, map_location="cpu")
    env_cfg = {**ckpt["env_cfg"], "episode_length_s": 2.0}  # short: the trials' outcomes do not matter here
    scenarios = ("mdp", "noise_0.2")
    eval_cfg = EvalCfg(every=1, scenarios=scenarios, trials=3, seed=11).to_dict()
    taken = []

    class Jobs(queue.Queue):
        def get(self, *args, **kwargs):
            taken.append(list(built))  # the envs built by the time a job is taken
            return super().get(*args, **kwargs)

    jobs, results = Jobs(), queue.Queue()
    policy = {**ckpt, "env_cfg": env_cfg}
    jobs.put((5, policy))
    jobs.put(None)
    serve(jobs, results, eval_cfg, "cpu", 0, env_cfg)
    status, iteration, result, _ = results.get_nowait()
    assert (status, iteration) == ("ok", 5), result
    assert taken[0] == list(scenarios) and built == list(scenarios)  # built before the first job, never again
    fresh = rl_evaluate.evaluate(policy, list(scenarios), trials=3, seed=11, device="cpu", log=lambda m: None)
    dump = lambda r: json.dumps(r, sort_keys=True, default=str)  # noqa: E731
    assert dump(result["scenarios"]) == dump(fresh["scenarios"])
