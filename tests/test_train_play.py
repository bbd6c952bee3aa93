"""The train / play / pick programs end to end (CPU, in-process).

- The CLI rejects bad options naming them.
- The whole train.py pipeline (config -> runner -> RPO -> stats wrapper -> summary) learns a tiny fake task.
- A short CPU training on the real landing env writes every artefact (rsl_rl checkpoints, params, TensorBoard
  scalars incl. landing success rate, policy_small.pt, summary.json), checkpoints reload to identical actions,
  --init_from / Ctrl-C behave, and play.py evaluates a checkpoint into a valid play.json.
- Fine-tuning the committed MDP policy on flicker 0.3 (real env, 256 envs, 24 iterations) clearly beats the same
  run with a zero learning rate.
"""

from __future__ import annotations

import csv
import json
import math
import os
import shutil
from dataclasses import asdict, dataclass

import pytest
import torch
from tensordict import TensorDict

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

from rsl_rl.env import VecEnv

import tasks
from rl.checkpoint import SMALL_FORMAT, build_actor, load_checkpoint, read_checkpoint_file
from rl.episode_stats import LandingStatsEnv
from rl import evaluate as rl_evaluate
from rl import selection, training
from rl.recipes import PAPER
from rl.cli import common, pick_checkpoint, play, train
from tasks.evaluation import failure_table, per_trial_rows, trial_metrics, wilson_interval

from helpers import PAPER_RUN

EPISODE_S = "2.0"


pytestmark = pytest.mark.usefixtures("single_torch_thread")


def train_summary(argv: list[str]) -> dict:
    """Train in-process with the CLI's options; the run's summary."""
    summary, _ = training.train(train.parse_args(PAPER_RUN + argv))
    return summary


# --------------------------------------------------------------------------------------------- CLI validation
@pytest.mark.parametrize(
    "argv, option",
    [
        (["--num_envs", "0"], "--num_envs"),
        (["--algo", "sac"], "--algo"),
        (["--scenario", "flicker_1.5"], "--scenario"),
        (["--scenario", "fog"], "--scenario"),
        (["--logger", "mlflow"], "--logger"),
        (["--episode_length_s", "-1"], "--episode_length_s"),
        (["--agent", "algorithm.gama=0.9"], "--agent"),
        (["--resume", "/nonexistent/model_1.pt"], "--resume"),
    ],
)
def test_train_rejects_invalid_options(capsys, argv, option):
    with pytest.raises(SystemExit) as exc:
        train.parse_args(argv)
    assert exc.value.code == 2
    assert option in capsys.readouterr().err


def test_train_rejects_unknown_env_option(tmp_path, capsys):
    with pytest.raises(SystemExit):
        train.parse_args([*PAPER_RUN, "--num_envs", "2", "--env", "spawn_radiuss=1", "--log_dir", str(tmp_path),
                          "--device", "cpu", "--max_iterations", "0"])
    assert "--env" in capsys.readouterr().err


@pytest.mark.parametrize("argv, option", [(["--trials", "0"], "--trials"), (["--scenarios", "rain"], "--scenarios"),
                                          ([], "--checkpoint"), (["--env", "obs_frame=body"], "--env"),
                                          (["--env", "spawn_radiuss=1"], "--env")])
def test_play_rejects_invalid_options(capsys, tmp_path, argv, option):
    base = [] if option == "--checkpoint" else ["--checkpoint", os.path.join(ROOT, "checkpoints", "rpo_mdp.pt")]
    with pytest.raises(SystemExit):
        play.parse_args(base + argv)
    assert option in capsys.readouterr().err


def test_override_parsing():
    parser = train.build_parser()
    out = common.parse_overrides(["algorithm.learning_rate=3e-4", "actor.hidden_dims=[64,64]", "run_name=x"],
                                 "--agent", parser)
    assert out == {"algorithm": {"learning_rate": 3e-4}, "actor": {"hidden_dims": [64, 64]}, "run_name": "x"}
    assert common.parse_overrides(["spawn_height=[1.0,2.0]", "yaw_term=yaw_angle", "sim.solver=mujoco"], "--env",
                                  parser) == {"spawn_height": [1.0, 2.0], "yaw_term": "yaw_angle",
                                              "sim": {"solver": "mujoco"}}


def test_task_option_sets_the_variant_and_env_overrides_apply_on_top():
    opts = train.parse_args(["--recipe", "paper", "--task", "soft_landing", "--env", "land_detect.end_episode=false"])
    env = opts.env_overrides
    assert env["reward"] == "soft_landing" and env["privileged_critic"] is True
    assert env["land_detect"] == {"enabled": True, "end_episode": False}
    assert train.parse_args(["--recipe", "paper"]).env_overrides == {}


def test_wilson_interval():
    lo, hi = wilson_interval(99, 100)
    assert lo == pytest.approx(0.9455, abs=1e-3) and hi == pytest.approx(0.9982, abs=1e-3)
    assert wilson_interval(0, 10)[0] == 0.0 and wilson_interval(10, 10)[1] == 1.0


def test_trial_metrics_break_the_failures_down():
    nan = float("nan")
    # trials: landed, ground before the deck, ground after bouncing off it, out of range, time-out after touching
    # the deck off target, time-out hovering, unfinished (no record)
    col = {"landed": [1, 0, 0, 0, 0, 0, nan], "crashed": [0, 1, 1, 0, 0, 0, nan],
           "out_of_range": [0, 0, 0, 1, 0, 0, nan], "time_out": [1, 0, 0, 0, 1, 1, nan],
           "stayed_on_deck": [1, 0, 0, 0, 0, 0, nan], "safe_landing": [1, 0, 0, 0, 0, 0, nan],
           "touchdown_speed": [0.5, nan, 2.0, nan, 0.8, nan, nan], "touchdown_tilt": [0.1, nan, 0.3, nan, 0.2, nan, nan],
           "touchdown_error": [0.1, nan, nan, nan, nan, nan, nan], "time_to_land": [2.0] + [nan] * 6,
           "final_distance": [0.05, 1.0, 1.0, 8.1, 0.4, 0.45, nan], "finished": [1, 1, 1, 1, 1, 1, 0]}
    m = trial_metrics({k: torch.tensor(v, dtype=torch.float32) for k, v in col.items()})
    assert m["successes"] == 1 and m["unfinished"] == 1 and m["safe_landings"] == 1
    assert m["safe_landing_rate"] == pytest.approx(1 / 7) and m["touchdown_tilt_deg"] == pytest.approx(math.degrees(0.1))
    assert m["failures"] == {"crash_before_deck": 1, "crash_after_deck": 1, "out_of_range": 1,
                             "time_out_touched_deck": 1, "time_out_never_touched": 1, "other": 1}
    table = failure_table({"scenarios": {"mdp": m}})
    assert table.splitlines()[-1] == "| mdp | 6 | 1 | 1 | 1 | 1 | 1 | 1 |"
    records = {k: torch.tensor(v, dtype=torch.float32) for k, v in col.items()}
    records.update(start_distance_xy=torch.full((7,), 3.0), start_height=torch.full((7,), 2.0),
                   episode_s=torch.tensor([20.0, 1.2, 3.4, 5.0, 20.0, 20.0, nan]))
    rows = per_trial_rows(records)
    assert [r["outcome"] for r in rows] == ["landed", "crash_before_deck", "crash_after_deck", "out_of_range",
                                            "time_out_touched_deck", "time_out_never_touched", "other"]
    assert rows[1]["episode_s"] == pytest.approx(1.2) and rows[1]["touchdown_speed"] is None


# ------------------------------------------------------------------------------- learning, on a fake landing task
@dataclass
class _FakeCfg:
    num_envs: int
    scenario: str
    episode_length_s: float = 0.2

    def to_dict(self) -> dict:
        return asdict(self)


class _FakeTask(VecEnv):
    """Reward for matching tanh(obs[:4]); fixed 20-step episodes; ``landed`` = good action at episode end."""

    def __init__(self, num_envs: int, scenario: str = "mdp", seed: int = 0, **_) -> None:
        self.num_envs, self.num_actions, self.max_episode_length, self.device = num_envs, 4, 20, "cpu"
        self.cfg = _FakeCfg(num_envs, scenario)
        self._gen = torch.Generator().manual_seed(seed)
        self.episode_length_buf = torch.zeros(num_envs, dtype=torch.int32)
        self.state = torch.randn(num_envs, 23, generator=self._gen)
        self.last_episode: dict[str, torch.Tensor] = {}

    def get_observations(self) -> TensorDict:
        return TensorDict({"policy": self.state[:, :13].clone(), "critic": self.state.clone()}, [self.num_envs])

    def step(self, actions):
        err = ((actions.clamp(-1, 1) - torch.tanh(self.state[:, :4])) ** 2).sum(-1)
        self.episode_length_buf += 1
        dones = self.episode_length_buf >= self.max_episode_length
        landed = dones & (err < 0.5)
        nan = torch.full((self.num_envs,), float("nan"))
        self.last_episode = {"done": dones, "landed": landed, "crashed": dones & ~landed,
                             "out_of_range": torch.zeros_like(dones), "time_out": torch.zeros_like(dones),
                             "stayed_on_deck": landed, "touchdown_speed": nan, "touchdown_error": nan,
                             "time_to_land": nan, "final_distance": err}
        self.state = 0.8 * self.state + 0.6 * torch.randn(self.num_envs, 23, generator=self._gen)
        self.episode_length_buf[dones] = 0
        return self.get_observations(), -err, dones, {"time_outs": torch.zeros_like(dones), "log": {}}


def test_train_pipeline_learns_fake_task(tmp_path, monkeypatch):
    monkeypatch.setattr(tasks, "make_env", lambda **kw: _FakeTask(**kw))
    summary, _ = training.train(train.parse_args([
        *PAPER_RUN, "--num_envs", "64", "--algo", "rpo", "--max_iterations", "40", "--seed", "1", "--device", "cpu",
        "--log_dir", str(tmp_path / "fake"), "--agent", "actor.hidden_dims=[64,64]", "critic.hidden_dims=[64,64]"]))
    assert summary["iterations"] == 40 and summary["env_steps"] == 64 * 16 * 40
    first, last = summary["mean_step_reward_first"], summary["mean_step_reward_last"]
    assert last > first + 0.5, (first, last)
    assert summary["success_rate"] > summary["whole_run"]["success_rate"]  # later episodes land more often


# ---------------------------------------------------------------------------------------- the real landing env
@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    """rpo, 256 envs, 2 s episodes, 12 iterations on the CPU (save_interval lowered so several ckpts exist)."""
    log_dir = tmp_path_factory.mktemp("train") / "rpo"
    args = train.parse_args([*PAPER_RUN, "--num_envs", "256", "--algo", "rpo", "--max_iterations", "12", "--seed", "0",
                             "--device", "cpu", "--episode_length_s", EPISODE_S, "--log_dir", str(log_dir),
                             "--run_name", "smoke", "--agent", "save_interval=5"])
    summary, runner = training.train(args)
    return summary, runner, str(log_dir)


def test_training_artefacts(trained):
    summary, runner, log_dir = trained
    files = set(os.listdir(log_dir))
    assert {"model_0.pt", "model_5.pt", "model_10.pt", "model_11.pt", "policy_small.pt", "summary.json"} <= files
    env_cfg = json.load(open(os.path.join(log_dir, "params", "env.json")))
    agent_cfg = json.load(open(os.path.join(log_dir, "params", "agent.json")))
    assert env_cfg["episode_length_s"] == float(EPISODE_S) and env_cfg["num_envs"] == 256
    assert agent_cfg["algorithm"]["class_name"] == "rl.rpo:RPO" and agent_cfg["max_iterations"] == 12
    on_disk = json.load(open(os.path.join(log_dir, "summary.json")))
    assert on_disk == json.loads(json.dumps(summary))
    assert summary["iterations"] == 12 and summary["env_steps"] == 256 * 16 * 12 and not summary["interrupted"]
    assert summary["agent_overrides"] == {**PAPER.agent, "save_interval": 5} and summary["init_from"] is None
    assert summary["obs_frame"] == env_cfg["obs_frame"] == "heading"
    assert summary["steps_per_s"] > 0 and summary["final_window"]["episodes"] > 0
    for key in ("success_rate", "crash_rate", "out_of_range_rate", "time_out_rate"):
        assert 0.0 <= summary[key] <= 1.0
    assert math.isfinite(summary["mean_episode_reward"])
    assert os.path.getsize(os.path.join(log_dir, "policy_small.pt")) < 2 * 1024 * 1024

    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    events = EventAccumulator(log_dir)
    events.Reload()
    tags = set(events.Tags()["scalars"])
    assert {"Landing/success_rate", "Landing/crash_rate", "Landing/safe_landing_rate", "Episode/safe_landing_rate",
            "Episode/success_rate", "Train/mean_reward",
            "Loss/value", "Loss/surrogate"} <= tags
    assert len(events.Scalars("Landing/success_rate")) >= 10
    assert all(math.isfinite(e.value) for e in events.Scalars("Loss/value"))


def _rollout_actions(actor, steps: int = 30, seed: int = 3) -> torch.Tensor:
    env = tasks.make_env(num_envs=16, device="cpu", seed=seed, episode_length_s=0.2)  # resets inside the window
    obs = env.get_observations()
    actor.reset()
    out = []
    with torch.inference_mode():
        for _ in range(steps):
            a = actor(obs)
            out.append(a.clone())
            obs, _, dones, _ = env.step(a)
            actor.reset(dones)
    return torch.stack(out)


def test_checkpoints_reload_to_identical_actions(trained):
    summary, runner, log_dir = trained
    reference = _rollout_actions(runner.get_inference_policy(device="cpu"))
    env = tasks.make_env(num_envs=16, device="cpu", seed=3, episode_length_s=0.2)
    for path in (summary["small_checkpoint"], summary["checkpoint"]):
        ckpt = load_checkpoint(path)
        assert ckpt["kind"] == ("small" if path.endswith("policy_small.pt") else "full")
        actor = build_actor(ckpt["agent_cfg"], env.get_observations(), env.num_actions, "cpu",
                            ckpt["actor_state_dict"])
        torch.testing.assert_close(_rollout_actions(actor), reference, rtol=0, atol=0)
    small = read_checkpoint_file(summary["small_checkpoint"])
    assert small["format"] == SMALL_FORMAT and "optimizer_state_dict" not in small
    assert small["env_cfg"]["episode_length_s"] == float(EPISODE_S)


def test_recurrent_checkpoint_roundtrip(tmp_path):
    summary, runner = training.train(train.parse_args([
        *PAPER_RUN, "--num_envs", "16", "--algo", "rpo_full", "--max_iterations", "2", "--device", "cpu",
        "--episode_length_s", "0.5", "--log_dir", str(tmp_path / "lstm")]))
    reference = _rollout_actions(runner.get_inference_policy(device="cpu"))
    env = tasks.make_env(num_envs=16, device="cpu", seed=3, episode_length_s=0.2)
    for path in (summary["small_checkpoint"], summary["checkpoint"]):
        ckpt = load_checkpoint(path)
        actor = build_actor(ckpt["agent_cfg"], env.get_observations(), 4, "cpu", ckpt["actor_state_dict"])
        assert actor.is_recurrent
        torch.testing.assert_close(_rollout_actions(actor), reference, rtol=0, atol=0)


def test_init_from_small_and_full_checkpoints(trained, tmp_path):
    summary, runner, log_dir = trained
    source = runner.alg.actor.state_dict()
    for name, ckpt in (("small", summary["small_checkpoint"]), ("full", summary["checkpoint"])):
        out, r2 = training.train(train.parse_args([
            *PAPER_RUN, "--num_envs", "8", "--algo", "rpo", "--max_iterations", "0", "--device", "cpu", "--scenario",
            "flicker_0.3", "--init_from", ckpt, "--log_dir", str(tmp_path / name)]))
        loaded = r2.alg.actor.state_dict()
        assert all(torch.equal(source[k], loaded[k]) for k in source)
        assert r2.current_learning_iteration == 0  # fine-tuning restarts the iteration counter
        assert out["init_from"] == ckpt and out["resume"] is None  # the summary says where it started


@pytest.mark.slow
def test_fine_tuning_on_the_real_env_learns(tmp_path):
    """Learning on the real landing env (CPU): the committed MDP policy, run with 30 % of its observation
    frames zeroed, is fine-tuned for two dozen iterations on 256 envs (the fine-tuning recipe, scaled down). The
    per-step reward of the last rollout must clearly beat the same run with a zero learning rate (same seed,
    same envs, same episode phase: the rise every run shows as the UAVs close in on the deck is not learning)."""
    ckpt = os.path.join(ROOT, "checkpoints", "rpo_full_mdp.pt")

    def run(name: str, lr: str) -> dict:
        return train_summary(["--num_envs", "256", "--algo", "rpo_full", "--scenario", "flicker_0.3", "--init_from",
                           ckpt, "--max_iterations", "24", "--seed", "0", "--device", "cpu", "--log_dir",
                           str(tmp_path / name), "--agent", f"algorithm.learning_rate={lr}"])

    frozen, tuned = run("frozen", "0.0"), run("tuned", "1e-3")
    assert frozen["mean_step_reward_first"] == pytest.approx(tuned["mean_step_reward_first"], rel=0.05)
    assert tuned["mean_step_reward_last"] > frozen["mean_step_reward_last"] + 0.3, (frozen, tuned)


def test_ctrl_c_saves_checkpoint(tmp_path, monkeypatch):
    original = LandingStatsEnv.step
    calls = {"n": 0}

    def interrupting_step(self, actions):
        calls["n"] += 1
        if calls["n"] == 40:  # during the third rollout
            raise KeyboardInterrupt
        return original(self, actions)

    monkeypatch.setattr(LandingStatsEnv, "step", interrupting_step)
    log_dir = tmp_path / "interrupted"
    assert train.main([*PAPER_RUN, "--num_envs", "8", "--algo", "rpo", "--max_iterations", "10", "--device", "cpu",
                       "--episode_length_s", EPISODE_S, "--log_dir", str(log_dir)]) == 130  # Ctrl-C's status
    summary = json.load(open(log_dir / "summary.json"))
    assert summary["interrupted"] and summary["iterations"] == 2
    assert os.path.isfile(summary["checkpoint"]) and summary["checkpoint"].endswith("_interrupted.pt")
    assert os.path.isfile(log_dir / "policy_small.pt") and os.path.isfile(log_dir / "summary.json")
    # The interrupted checkpoint resumes.
    monkeypatch.setattr(LandingStatsEnv, "step", original)
    resumed = train_summary(["--num_envs", "8", "--algo", "rpo", "--max_iterations", "1", "--device", "cpu",
                          "--episode_length_s", EPISODE_S, "--log_dir", str(tmp_path / "resumed"),
                          "--resume", summary["checkpoint"]])
    assert resumed["last_iteration"] >= 1 and not resumed["interrupted"]


@pytest.mark.slow
def test_play_writes_valid_json(trained, tmp_path, capsys):
    summary, runner, log_dir = trained
    out = tmp_path / "play"
    result = play.main(["--checkpoint", summary["small_checkpoint"], "--scenarios", "mdp,flicker_0.3",
                        "--trials", "16", "--seed", "1", "--device", "cpu", "--out", str(out),
                        "--episode_length_s", EPISODE_S])
    printed = capsys.readouterr().out
    assert "| scenario |" in printed and "| flicker_0.3 |" in printed
    on_disk = json.load(open(out / "play.json"))
    assert on_disk == result and on_disk["seed"] == 1 and on_disk["checkpoint"] == summary["small_checkpoint"]
    assert set(on_disk["scenarios"]) == {"mdp", "flicker_0.3"}
    for m in on_disk["scenarios"].values():
        assert m["trials"] == 16 and m["unfinished"] == 0
        lo, hi = m["success_ci95"]
        assert 0.0 <= lo <= m["success_rate"] <= hi <= 1.0
        assert m["success_rate"] == m["successes"] / 16
        if m["successes"] == 0:
            assert m["touchdown_error_m"] is None
    assert os.path.isfile(out / "play.md") and os.path.isfile(out / "play.csv")
    with open(out / "trials.csv") as f:  # one row per trial, outcomes adding up to the counts
        rows = list(csv.DictReader(f))
    assert len(rows) == 32 and {r["scenario"] for r in rows} == {"mdp", "flicker_0.3"}
    for name, m in on_disk["scenarios"].items():
        outcomes = [r["outcome"] for r in rows if r["scenario"] == name]
        assert outcomes.count("landed") == m["successes"]
        assert all(outcomes.count(k) == v for k, v in m["failures"].items())
    assert all(0.0 <= float(r["start_distance_xy"]) <= 5.5 and 0.0 < float(r["episode_s"]) for r in rows)
    # A full rsl_rl checkpoint evaluates to the same numbers (same policy, same seed).
    full = rl_evaluate.evaluate(summary["checkpoint"], ["mdp"], trials=16, seed=1, device="cpu",
                         env_overrides={"episode_length_s": float(EPISODE_S)})
    assert full["scenarios"]["mdp"] == result["scenarios"]["mdp"]


@pytest.mark.slow
def test_pick_checkpoint_keeps_the_best_validated_iteration(trained, tmp_path):
    """pick_checkpoint evaluates iterations 5, 10 and the last (11), keeps the most successful (later on ties)
    as a small checkpoint holding exactly that iteration's actor, and its recorded count reproduces on freshly
    built envs (the candidates after the first fly the kept envs of the first)."""
    summary, runner, log_dir = trained
    work = tmp_path / "run"
    shutil.copytree(log_dir, work)
    info = pick_checkpoint.main(["--log_dir", str(work), "--scenario", "mdp", "--trials", "8", "--seed", "11",
                                 "--every", "5", "--min_iteration", "5", "--device", "cpu",
                                 "--episode_length_s", EPISODE_S])
    scores = {int(k): v for k, v in info["successes"].items()}
    assert sorted(scores) == [5, 10, 11] and info["last_iteration"] == 11
    assert info["iteration"] == max(scores, key=lambda it: (scores[it], it))
    assert json.load(open(work / "pick.json")) == info
    best = load_checkpoint(str(work / "policy_best.pt"))
    chosen = load_checkpoint(str(work / f"model_{info['iteration']}.pt"))
    assert best["kind"] == "small" and best["iter"] == chosen["iter"]
    assert all(torch.equal(best["actor_state_dict"][k], v) for k, v in chosen["actor_state_dict"].items())
    again = rl_evaluate.evaluate(str(work / "policy_best.pt"), ["mdp"], trials=8, seed=11, device="cpu",
                          env_overrides={"episode_length_s": float(EPISODE_S)})
    assert again["scenarios"]["mdp"]["successes"] == scores[info["iteration"]]


@pytest.mark.parametrize("held, chosen", [(5, "incumbent"), (3, "run")])
def test_pick_checkpoint_keeps_an_incumbent_that_validates_strictly_better(trained, tmp_path, monkeypatch, held,
                                                                           chosen):
    """--incumbent C competes on the same trials: kept (as policy_best.pt) only when it lands strictly more than
    the run's best iteration; a tie keeps the run's pick."""
    _, _, log_dir = trained
    work = tmp_path / "run"
    shutil.copytree(log_dir, work)
    incumbent = os.path.join(ROOT, "checkpoints", "rpo_mdp.pt")
    calls = []

    def fake_evaluate(path, scenarios, trials, seed, device, env_overrides, log, env_cache):
        calls.append((os.path.basename(path), tuple(scenarios), trials, seed))
        return {"scenarios": {scenarios[0]: {"successes": held if path == incumbent else 3}}}

    monkeypatch.setattr(selection, "evaluate", fake_evaluate)
    info = pick_checkpoint.main(["--log_dir", str(work), "--scenario", "flicker_0.3", "--trials", "8", "--seed", "11",
                                 "--every", "5", "--min_iteration", "5", "--device", "cpu", "--incumbent", incumbent])
    assert {c[1:] for c in calls} == {(("flicker_0.3",), 8, 11)} and calls[-1][0] == "rpo_mdp.pt"
    assert info["incumbent"] == {"checkpoint": incumbent, "successes": held} and info["chosen"] == chosen
    assert info["iteration"] == 11  # the run's own pick is still recorded (all tied at 3: the last)
    best = load_checkpoint(str(work / "policy_best.pt"))
    source = load_checkpoint(incumbent if chosen == "incumbent" else str(work / "model_11.pt"))
    assert all(torch.equal(best["actor_state_dict"][k], v) for k, v in source["actor_state_dict"].items())
    with pytest.raises(SystemExit):
        pick_checkpoint.main(["--log_dir", str(work), "--scenario", "mdp", "--incumbent", str(tmp_path / "none.pt")])


def test_pick_checkpoint_can_sum_safe_landings_over_several_scenarios(trained, tmp_path, monkeypatch):
    """--scenario a,b --metric safe_landings: every candidate is evaluated once on both scenarios, its score is
    the sum of their safe landings (not the paper's landings), and pick.json keeps the per-scenario counts."""
    _, _, log_dir = trained
    work = tmp_path / "run"
    shutil.copytree(log_dir, work)
    # iteration -> (successes, safe landings) per scenario: 10 lands most, 5 lands most safely in sum
    table = {5: {"mdp": (6, 5), "flicker_0.5": (4, 4)}, 10: {"mdp": (8, 2), "flicker_0.5": (8, 2)},
             11: {"mdp": (7, 6), "flicker_0.5": (5, 1)}}
    calls = []

    def fake_evaluate(path, scenarios, trials, seed, device, env_overrides, log, env_cache):
        it = int(os.path.basename(path)[len("model_"):-3])
        calls.append((it, tuple(scenarios)))
        return {"scenarios": {s: {"successes": table[it][s][0], "safe_landings": table[it][s][1]}
                              for s in scenarios}}

    monkeypatch.setattr(selection, "evaluate", fake_evaluate)
    info = pick_checkpoint.main(["--log_dir", str(work), "--scenario", "mdp,flicker_0.5", "--metric",
                                 "safe_landings", "--trials", "8", "--every", "5", "--min_iteration", "5",
                                 "--device", "cpu"])
    assert calls == [(5, ("mdp", "flicker_0.5")), (10, ("mdp", "flicker_0.5")), (11, ("mdp", "flicker_0.5"))]
    assert info["metric"] == "safe_landings" and info["safe_landings"] == {"5": 9, "10": 4, "11": 7}
    assert info["iteration"] == 5 and info["per_scenario"]["11"] == {"mdp": 6, "flicker_0.5": 1}
    assert load_checkpoint(str(work / "policy_best.pt"))["iter"] == load_checkpoint(str(work / "model_5.pt"))["iter"]


def test_pick_checkpoint_candidates_and_ties(tmp_path):
    for it in (0, 50, 100, 150, 200, 250, 499):
        (tmp_path / f"model_{it}.pt").touch()
    (tmp_path / "policy_small.pt").touch()
    its = [it for it, _ in selection.candidates(tmp_path, every=100, min_iteration=100)]
    assert its == [100, 200, 499]
    assert selection.pick({100: 7, 200: 9, 499: 9}) == 499 and selection.pick({100: 9, 499: 8}) == 100
    (tmp_path / "empty").mkdir()
    with pytest.raises(FileNotFoundError, match="--log_dir"):
        selection.candidates(tmp_path / "empty", 100, 100)


@pytest.mark.parametrize("argv, option", [
    (["--scenario", "flicker_x"], "--scenario"),
    (["--scenario", "mdp", "--trials", "0"], "--trials"),
    (["--scenario", "mdp", "--device", "nodevice"], "--device"),
    (["--scenario", "mdp,flicker_x"], "--scenario"),
    (["--scenario", "mdp", "--metric", "crashes"], "--metric"),
])
def test_pick_checkpoint_rejects_invalid_options(capsys, tmp_path, argv, option):
    with pytest.raises(SystemExit):
        pick_checkpoint.main(["--log_dir", str(tmp_path), *argv])
    assert option in capsys.readouterr().err
