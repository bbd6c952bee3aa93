"""Faults stay where they happen: a NaN / inf action or a blown-up physics state ends and resets only its own env,
is counted, leaks no non-finite value into observations, rewards or logs, and leaves the other envs of the batch
bit-identical to a run without the fault (both solvers)."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from helpers import PAPER_RUN, tiny_train
from tasks import make_env
from rl.checkpoint import read_checkpoint_file


def _run(n, steps, fault=None, solver="xpbd", seed=0, actions_fn=None):
    """Step ``n`` envs for ``steps`` steps with a fixed action sequence; ``fault(env, k, actions)`` may inject a
    fault at step k. Returns (obs list, reward list, done list, last extras, env)."""
    env = make_env("noise_0.1_rates", num_envs=n, device="cpu", seed=seed, sim={"solver": solver},
                   episode_length_s=5.0)
    gen = torch.Generator().manual_seed(7)
    hover = env.cfg.quadrotor.hover_action
    out = []
    extras = None
    for k in range(steps):
        a = (hover + 0.1 * torch.randn(n, 4, generator=gen)).float()
        if fault is not None:
            a = fault(env, k, a)
        obs, rew, done, extras = env.step(a)
        out.append((obs["policy"].clone(), obs["critic"].clone(), rew.clone(), done.clone()))
    return out, extras, env


def _assert_isolated(clean, faulty, bad: list[int], n: int):
    good = [i for i in range(n) if i not in bad]
    for (p0, c0, r0, d0), (p1, c1, r1, d1) in zip(clean, faulty):
        for t in (p1, c1, r1):
            assert torch.isfinite(t).all()
        assert torch.equal(p0[good], p1[good]) and torch.equal(c0[good], c1[good])
        assert torch.equal(r0[good], r1[good]) and torch.equal(d0[good], d1[good])


@pytest.mark.parametrize("value", [math.nan, math.inf, -math.inf])
def test_a_nonfinite_action_resets_only_its_env_and_is_counted(value):
    n, k_fault = 4, 5

    def fault(env, k, a):
        if k == k_fault:
            a[2, 1] = value
        return a

    clean, _, _ = _run(n, 12)
    faulty, extras, env = _run(n, 12, fault)
    _assert_isolated(clean, faulty, [2], n)
    assert bool(faulty[k_fault][3][2]) and not bool(clean[k_fault][3][2])  # that env's episode ended there
    assert float(extras["log"]["nonfinite_actions"]) == 1.0 and float(extras["log"]["nonfinite_resets"]) == 0.0
    assert all(math.isfinite(float(v)) for v in extras["log"].values())
    assert not torch.isnan(faulty[k_fault + 1][0][2]).any()


def test_actions_of_the_wrong_type_shape_or_device_raise_naming_what_was_expected():
    env = make_env("mdp", num_envs=2, device="cpu")
    with pytest.raises(TypeError, match="float32"):
        env.step(torch.zeros(2, 4, dtype=torch.float64))
    with pytest.raises(TypeError, match="torch.Tensor"):
        env.step(np.zeros((2, 4), dtype=np.float32))
    with pytest.raises(ValueError, match=r"shape \(2, 4\)"):
        env.step(torch.zeros(2, 5))
    with pytest.raises(ValueError, match="device"):
        env.step(torch.zeros(2, 4, device="meta"))


def _place(env, i, pos=None, lin_vel=None, quat=None):
    pose, twist = env.world.drone_state()
    p = pose[i, :3].numpy() if pos is None else np.asarray(pos, dtype=np.float32)
    q = pose[i, 3:].numpy() if quat is None else np.asarray(quat, dtype=np.float32)
    v = twist[i, :3].numpy() if lin_vel is None else np.asarray(lin_vel, dtype=np.float32)
    env.world.set_drone_state([i], p[None], q[None], v[None], twist[i, 3:].numpy()[None])


FAULTS = {
    "nan_state": lambda env, i: _place(env, i, pos=(math.nan, 0.0, 2.0)),
    "huge_velocity": lambda env, i: _place(env, i, lin_vel=(3e4, -2e4, 5e4)),
    "inside_the_deck": lambda env, i: _place(env, i, pos=tuple(env.platform_state()[i, :2].tolist()) + (0.30,)),
}


@pytest.mark.parametrize("solver", ["xpbd", "mujoco"])
@pytest.mark.parametrize("kind", list(FAULTS))
def test_a_blown_up_body_state_is_isolated_and_reset(solver, kind):
    n, k_fault, bad = 3, 4, 1

    def fault(env, k, a):
        if k == k_fault:
            FAULTS[kind](env, bad)
        return a

    clean, _, _ = _run(n, 10, solver=solver)
    faulty, extras, env = _run(n, 10, fault, solver=solver)
    _assert_isolated(clean, faulty, [bad], n)
    if kind == "nan_state":
        assert bool(faulty[k_fault][3][bad]) and float(extras["log"]["nonfinite_resets"]) == 1.0
    if kind == "huge_velocity":  # leaves the range in one step: ended as out of range
        assert bool(faulty[k_fault][3][bad])
    assert all(math.isfinite(float(v)) for v in extras["log"].values())


# ------------------------------------------------------------------------------------- resume and crash safety
@pytest.mark.usefixtures("single_torch_thread")
@pytest.mark.parametrize("algo", ["rpo", "rpo_full"])
def test_a_resumed_run_ends_bit_identical_to_an_uninterrupted_one(tmp_path, algo):
    """N = 2 iterations, then --resume for M = 1 more, against N + M = 3 in one go (CPU, XPBD): weights, optimizer
    state (incl. the adaptive learning rate), observation normalisers and the env's state match exactly."""
    full, r_full = tiny_train(tmp_path / "full", 3, algo, save_interval=1)
    part, _ = tiny_train(tmp_path / "part", 2, algo, save_interval=1)
    resumed, r_res = tiny_train(tmp_path / "resumed", 1, algo, save_interval=1, resume=tmp_path / "part" / "model_1.pt")
    assert r_res.resumed_exactly and resumed["last_iteration"] == full["last_iteration"] == 2
    a = read_checkpoint_file(tmp_path / "full" / "model_2.pt")
    b = read_checkpoint_file(tmp_path / "resumed" / "model_2.pt")
    for key in ("actor_state_dict", "critic_state_dict"):
        assert a[key].keys() == b[key].keys()
        for k in a[key]:
            assert torch.equal(a[key][k], b[key][k]), (key, k)
    assert a["optimizer_state_dict"]["param_groups"][0]["lr"] == b["optimizer_state_dict"]["param_groups"][0]["lr"]
    for k, v in a["resume"]["env"]["arrays"].items():
        assert np.array_equal(v, b["resume"]["env"]["arrays"][k], equal_nan=True), k


def test_a_resume_without_the_env_state_continues_the_iteration_counter(tmp_path):
    """A checkpoint without the exact-resume entry (rsl_rl's own format) resumes weights and optimizer only, and
    still continues with the iteration after the saved one (no iteration index is run twice)."""
    part, _ = tiny_train(tmp_path / "part", 2, "rpo", save_interval=1)
    ck = read_checkpoint_file(tmp_path / "part" / "model_1.pt")
    del ck["resume"]
    torch.save(ck, tmp_path / "rsl_rl_format.pt")
    resumed, runner = tiny_train(tmp_path / "resumed", 2, "rpo", save_interval=1, resume=tmp_path / "rsl_rl_format.pt")
    assert not runner.resumed_exactly
    assert part["last_iteration"] == 1 and resumed["last_iteration"] == 3
    assert sorted(p.name for p in (tmp_path / "resumed").glob("model_*.pt")) == ["model_2.pt", "model_3.pt"]


def test_checkpoints_are_written_atomically(tmp_path, monkeypatch):
    """A save that dies mid-write leaves the previous file intact and no partial file under the real name."""
    from rl.checkpoint import load_checkpoint, save_small_checkpoint

    model = torch.nn.Linear(2, 2)
    path = tmp_path / "policy_small.pt"
    save_small_checkpoint(str(path), model, model, {"a": 1}, None, 1)
    before = path.read_bytes()
    real_save = torch.save

    def dying_save(obj, f, *args, **kwargs):
        with open(f, "wb") as fh:
            fh.write(b"partial")
        raise KeyboardInterrupt

    monkeypatch.setattr(torch, "save", dying_save)
    with pytest.raises(KeyboardInterrupt):
        save_small_checkpoint(str(path), model, model, {"a": 2}, None, 2)
    monkeypatch.setattr(torch, "save", real_save)
    assert path.read_bytes() == before and load_checkpoint(str(path))["iter"] == 1
    assert [p.name for p in tmp_path.iterdir()] == ["policy_small.pt"]


@pytest.mark.slow
def test_a_training_killed_while_writing_checkpoints_resumes_from_the_last_complete_one(tmp_path):
    """SIGKILL a training process that saves every iteration; every model_<it>.pt left is complete, and
    ``--resume <log dir>`` continues from the latest one."""
    import os
    import signal
    import subprocess
    import sys
    import time

    from rl.checkpoint import latest_checkpoint, load_checkpoint

    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    log = tmp_path / "run"
    cmd = [sys.executable, os.path.join(root, "tools", "train.py"), *PAPER_RUN, "--num_envs", "16", "--algo", "rpo",
           "--seed", "3",
           "--max_iterations", "10000", "--device", "cpu", "--episode_length_s", "0.5", "--log_dir", str(log),
           "--agent", "save_interval=1"]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        deadline = time.time() + 300
        while time.time() < deadline and not (log / "model_4.pt").exists():
            time.sleep(0.05)
        time.sleep(0.37)  # somewhere inside a later iteration or save
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait()
    assert (log / "model_4.pt").exists()
    saved = sorted(p for p in log.glob("model_*.pt"))
    for p in saved:  # no partial file under a checkpoint's name
        assert load_checkpoint(str(p))["iter"] == int(p.stem.split("_")[1])
    last = latest_checkpoint(str(log))
    summary, runner = tiny_train(tmp_path / "resumed", 2, "rpo", save_interval=1, resume=log)
    assert runner.resumed_exactly and summary["resume"] == last
    assert summary["last_iteration"] == load_checkpoint(last)["iter"] + 2


@pytest.mark.slow
def test_short_soak_loses_and_leaks_nothing():
    """The CI soak: 200 k env steps of hostile actions with NaN / inf bursts over five scenario families."""
    from tasks.soak import DEFAULT_SCENARIOS, soak

    rep = soak(num_envs=256, steps=160, scenarios=DEFAULT_SCENARIOS, device="cpu", log=lambda m: None)
    assert rep.env_steps == 256 * 160 * len(DEFAULT_SCENARIOS) >= 200_000
    assert rep.faults_injected > 100 and rep.faults_counted == rep.faults_injected
    assert rep.faults_lost == rep.faults_not_reset == rep.leaked_nonfinite == rep.healthy_mismatches == 0
    assert rep.bad_calls_rejected == 4 * len(DEFAULT_SCENARIOS)
    assert rep.memory_growth_mib < 16.0, rep.step_growth_mib


def test_a_soak_without_the_isolation_check_runs_the_faulty_env_alone_with_the_default_sim():
    """``check_isolation=False`` (``--no_isolation_check``, the fast GPU soak): every fault still counted and reset,
    nothing leaked, and the healthy envs' bit-identity reported as not checked (None), not as 0."""
    from tasks.soak import soak

    rep = soak(num_envs=16, steps=40, scenarios=["mdp"], device="cpu", fault_fraction=0.25, fault_rate=0.5,
               log=lambda m: None, check_isolation=False)
    assert rep.env_steps == 16 * 40 and rep.faults_injected > 20 and rep.faults_counted == rep.faults_injected
    assert rep.faults_lost == rep.faults_not_reset == rep.leaked_nonfinite == 0
    assert rep.healthy_mismatches is None and rep.ok and rep.to_dict()["healthy_mismatches"] is None


@pytest.mark.slow
def test_a_time_limited_soak_shares_the_time_among_its_scenarios_and_counts_only_the_steps_it_ran():
    import time

    from tasks.soak import soak

    scenarios = ["mdp", "flicker_0.3_rates"]
    # load the kernels first (a cached Warp module can take seconds to load on a slow machine, which would eat the
    # first share), so that the timed run measures the sharing; its wall time (the scenarios' env builds and one
    # step each, which no deadline can interrupt) is what the timed run may overrun its limit by
    t0 = time.perf_counter()
    soak(num_envs=32, steps=1, scenarios=scenarios, device="cpu", fault_fraction=0.25, fault_rate=1.0,
         log=lambda m: None)
    builds = time.perf_counter() - t0
    # each scenario's share (half the limit) holds both scenarios' builds and a step each, as the warm-up measured
    # them on this machine, and 5 s more of steps: a slow machine whose builds eat a fixed share would leave the
    # second scenario no step
    limit = 10.0 + 2.0 * builds
    t0 = time.perf_counter()
    # fault_rate 1: every faulty env bursts at every step, so that a slow machine that fits only a step or two into
    # each share still injects (and must count) faults
    rep = soak(num_envs=32, steps=100_000, scenarios=scenarios, device="cpu", fault_fraction=0.25, fault_rate=1.0,
               log=lambda m: None, time_limit_s=limit)
    wall = time.perf_counter() - t0
    # one step past each share and the builds at most, and the report: seconds on a slow, loaded machine (the
    # 100,000 steps asked for would take hours)
    assert wall < limit + builds + 5.0, (wall, builds, limit)
    assert len(rep.steps_run) == 2 and all(0 < k < 100_000 for k in rep.steps_run), (rep.steps_run, builds, limit)
    assert rep.env_steps == 32 * sum(rep.steps_run) and rep.time_limit_s == limit
    assert rep.faults_injected > 0 and rep.faults_counted == rep.faults_injected
    assert rep.faults_lost == rep.faults_not_reset == rep.leaked_nonfinite == rep.healthy_mismatches == 0
    with pytest.raises(ValueError, match="time_limit_s"):
        soak(num_envs=4, steps=1, scenarios=["mdp"], time_limit_s=0.0)


# --------------------------------------------------------------------------------------------------- determinism
def test_the_same_evaluation_twice_writes_byte_identical_files(tmp_path):
    import os

    from rl.evaluate import evaluate
    from tasks.evaluation import write_outputs

    ckpt = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "checkpoints", "rpo_full_mdp.pt")
    for run in ("a", "b"):
        per_trial: dict = {}
        r = evaluate(ckpt, ["flicker_0.3_rates"], trials=8, seed=5, device="cpu", per_trial=per_trial,
                     env_overrides={"episode_length_s": 2.0}, log=lambda m: None)
        write_outputs(r, str(tmp_path / run), per_trial)
    for name in ("play.json", "trials.csv", "play.md", "play.csv"):
        assert (tmp_path / "a" / name).read_bytes() == (tmp_path / "b" / name).read_bytes(), name


@pytest.mark.usefixtures("single_torch_thread")
def test_the_same_training_twice_gives_identical_losses_and_weights(tmp_path):
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    runs = [tiny_train(tmp_path / name, 3, "rpo_full", save_interval=1) for name in ("a", "b")]
    losses = []
    for name in ("a", "b"):
        ev = EventAccumulator(str(tmp_path / name))
        ev.Reload()
        losses.append({t: [e.value for e in ev.Scalars(t)] for t in ("Loss/value", "Loss/surrogate")})
    assert losses[0] == losses[1] and len(losses[0]["Loss/value"]) == 3
    a, b = (r[1].alg._raw_actor.state_dict() for r in runs)
    assert all(torch.equal(a[k], b[k]) for k in a)


def test_the_deterministic_solver_reaches_newton_and_leaves_cpu_physics_bit_identical():
    """``sim.deterministic_solver`` compiles XPBD's kernels in Warp's run-to-run mode (what makes CUDA repeat, measured
    in docs/reliability.md); on the CPU, where threads run in order, two touchdowns on the deck (a UAV resting on its
    skids, one landing hard) and 1 s on it give the same state bit for bit as without it."""
    import warp as wp
    from newton._src.solvers.xpbd import kernels as xpbd_kernels

    from helpers import two_touchdowns

    states = []
    for det in (False, True):
        env = two_touchdowns(2.0, sim={"deterministic_contacts": True, "deterministic_solver": det})
        mode = wp.get_module_options(module=xpbd_kernels)["deterministic"]
        assert mode == (wp.DeterministicMode.RUN_TO_RUN if det else wp.DeterministicMode.NOT_GUARANTEED)
        act = torch.tensor([[-0.6] * 4, [-1.0] * 4])
        on_deck = env.obs_layouts["critic"]["on_deck"].slice
        for _ in range(100):
            o, _, _, _ = env.step(act.clone())
            assert o["critic"][0, on_deck] > 0.5  # the resting UAV stays in contact: the contact kernels run every step
        states.append(torch.cat([x.clone() for x in env.world.drone_state()], 1))
    assert torch.equal(states[0], states[1])
