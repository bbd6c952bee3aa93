#!/usr/bin/env python
"""Headless evaluation: success table of a policy over held-out trajectories.

Example (from the repository root)::

    python tools/play.py --checkpoint logs/rpo_full/mdp/<run>/policy_small.pt \\
        --scenarios mdp,flicker_0.3,noise_0.25 --trials 100 --seed 1 --out results/rpo_full

For each scenario this builds ``make_env(scenario, num_envs=trials, trajectory_set="heldout",
heldout_seed=seed, seed=seed)``, runs the deterministic policy (Gaussian mean; recurrent state reset at
every episode boundary) and records exactly the first episode of each env: ``trials`` independent trials.
A trial succeeds if the UAV lands on the deck before any crash or out-of-range (the env's ``landed`` flag).

Outputs: a Markdown table on stdout and ``<out>/play.json`` (plus ``play.md``, ``play.csv``, and ``trials.csv``
with one row per trial: its outcome, start distance and height, episode length, touchdown values)::

    {"scenarios": {"mdp": {"trials": 100, "successes": 99, "success_rate": 0.99,
                           "success_ci95": [lo, hi],              # Wilson score interval
                           "crash_rate": ..., "out_of_range_rate": ..., "time_out_rate": ...,
                           "stayed_on_deck_rate": ...,            # among landed trials
                           "touchdown_error_m": ..., "touchdown_speed_mps": ..., "time_to_land_s": ...,
                                                                 # means over landed trials (null if none)
                           "final_distance_m": ...,               # mean over all trials
                           "failures": {"crash_before_deck": ..., ...}}},  # FAILURE_MODES counts
     "checkpoint": ..., "controller": "policy", "seed": ..., "trials": ..., "device": ...}

Extension points: :data:`CONTROLLERS` maps ``--controller`` names to factories ``(args, env) -> Controller``
(an object with ``reset(dones=None)`` and ``__call__(obs) -> actions``); :func:`evaluate` is the importable API.
"""

from __future__ import annotations

import os
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
if ROOT not in sys.path:
    sys.path.insert(0, ROOT)

import argparse  # noqa: E402
import csv  # noqa: E402
import json  # noqa: E402
import math  # noqa: E402
from collections.abc import Callable  # noqa: E402
from typing import Any, Protocol  # noqa: E402

import numpy as np  # noqa: E402
import torch  # noqa: E402

from rl.checkpoint import build_actor, load_checkpoint  # noqa: E402

RECORD_KEYS = ("landed", "crashed", "out_of_range", "time_out", "stayed_on_deck",
               "touchdown_speed", "touchdown_error", "time_to_land", "final_distance")
"""Fields of ``env.last_episode`` recorded per trial."""


class Controller(Protocol):
    """What :func:`run_trials` drives: a batched, possibly stateful, deterministic controller."""

    def reset(self, dones: torch.Tensor | None = None) -> None:
        """Reset internal state of all envs (``None``) or of the envs where ``dones`` is True."""

    def __call__(self, obs) -> torch.Tensor:
        """Actions (num_envs, num_actions) for the observation TensorDict."""


class PolicyController:
    """A trained rsl_rl actor (deterministic mean action) loaded from a full or small checkpoint."""

    def __init__(self, checkpoint: str | dict, env, device: str | torch.device) -> None:
        ckpt = checkpoint if isinstance(checkpoint, dict) else load_checkpoint(checkpoint, map_location=device)
        if ckpt["agent_cfg"] is None:
            raise ValueError(f"{ckpt['path']}: full checkpoint without params/agent.json next to it; "
                             "cannot rebuild the actor (use the run's policy_small.pt)")
        self.checkpoint = ckpt
        self.actor = build_actor(ckpt["agent_cfg"], env.get_observations().to(device), env.num_actions, device,
                                 ckpt["actor_state_dict"])
        self.device = device

    def reset(self, dones: torch.Tensor | None = None) -> None:
        self.actor.reset(dones)

    def __call__(self, obs) -> torch.Tensor:
        return self.actor(obs.to(self.device))


def _lee_ekf(mode: str) -> Callable[[argparse.Namespace, Any], Controller]:
    def make(args: argparse.Namespace, env) -> Controller:
        from uav_warp.control import LeeEkfController

        return LeeEkfController(env.cfg, env.num_envs, env.device, mode=mode, dt=env.cfg.sim.dt)

    return make


CONTROLLERS: dict[str, Callable[[argparse.Namespace, Any], Controller]] = {
    "policy": lambda args, env: PolicyController(args.checkpoint, env, args.device),
    "lee_ekf": _lee_ekf("naive"),
    "lee_ekf:naive": _lee_ekf("naive"),
    "lee_ekf:gated": _lee_ekf("gated"),
}
"""``--controller`` name -> factory ``(args, env) -> Controller``."""


def wilson_interval(successes: int, n: int, z: float = 1.959964) -> tuple[float, float]:
    """Wilson score interval for a binomial proportion (95% for the default ``z``)."""
    if n <= 0:
        return (0.0, 1.0)
    p = successes / n
    denom = 1.0 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denom
    lo = 0.0 if successes == 0 else max(0.0, centre - half)  # exact bounds at the ends (no rounding)
    hi = 1.0 if successes == n else min(1.0, centre + half)
    return (lo, hi)


class TrialObserver(Protocol):
    """Watches the first K trials of :func:`run_trials` (USD recording, plots)."""

    def start(self, env, obs) -> None:
        """Called once with the initial observation."""

    def step(self, env, obs, alive: torch.Tensor) -> None:
        """After every step; ``alive`` (num_envs,) marks envs still in their first episode."""

    def finish(self, records: dict[str, torch.Tensor]) -> None:
        """Once all trials ended, with :func:`run_trials`' records."""


def _outcome(records: dict[str, torch.Tensor], k: int) -> str:
    for key, name in (("landed", "landed"), ("crashed", "crashed"), ("out_of_range", "out_of_range")):
        if float(records[key][k].nan_to_num(0.0)) > 0.5:
            return name
    return "none"


class _FirstTrials:
    """Host copies of the first K trials' UAV pose, platform pose, thrust and deck contact per step."""

    def __init__(self, k: int):
        self.k = k
        self.uav, self.husky, self.thrust, self.on_deck, self.alive = [], [], [], [], []

    def capture(self, env, obs, alive) -> None:
        k = min(self.k, env.num_envs)
        bq = env.world.state_0.body_q.numpy().reshape(env.num_envs, 2, 7)[:k]
        self.uav.append(bq[:, 0].copy())
        self.husky.append(bq[:, 1].copy())
        self.thrust.append(env.world.thrust.numpy()[:k].copy())
        self.on_deck.append(obs["critic"][:k, 20].cpu().numpy() > 0.5)
        self.alive.append(alive[:k].cpu().numpy().copy())

    start = lambda self, env, obs: self.capture(env, obs, torch.ones(env.num_envs, dtype=torch.bool))  # noqa: E731
    step = capture


class UsdObserver(_FirstTrials):
    """``--usd``: the first K trials as an animated USD stage (poses held after a trial ends)."""

    def __init__(self, path: str, k: int):
        super().__init__(k)
        self.path = path

    def finish(self, records) -> None:
        from uav_warp.usd.recorder import RolloutRecorder

        k = self.uav[0].shape[0]
        rec = RolloutRecorder(self.path, self.quad, self.husky_params, k, fps=self.fps)
        uav, husky = self.uav[0].copy(), self.husky[0].copy()
        for t in range(len(self.uav)):
            live = self.alive[t]
            uav[live], husky[live] = self.uav[t][live], self.husky[t][live]
            thrust = np.where(live[:, None], self.thrust[t], 0.0)
            rec.record(uav, husky, thrust, self.on_deck[t] & live)
        rec.close([_outcome(records, i) for i in range(k)])

    def start(self, env, obs) -> None:
        self.quad, self.husky_params, self.fps = env.cfg.quadrotor, env.cfg.husky, 1.0 / env.cfg.sim.dt
        super().start(env, obs)


class PlotObserver(_FirstTrials):
    """``--plot``: 3D and top-down paths of the first K trials with their touchdown points."""

    def __init__(self, path: str, k: int, title: str):
        super().__init__(k)
        self.path, self.title = path, title

    def finish(self, records) -> None:
        from tools.plots import plot_landing_paths

        alive = np.stack(self.alive)
        uav = np.stack(self.uav)[..., :3]
        deck = np.stack(self.husky)[..., :2]
        on = np.stack(self.on_deck) & alive
        touch = [tuple(uav[np.argmax(on[:, i]), i]) if on[:, i].any() else None for i in range(uav.shape[1])]
        plot_landing_paths(self.path, uav, deck, alive, touch, [_outcome(records, i) for i in range(uav.shape[1])],
                           self.title)


@torch.inference_mode()
def run_trials(env, controller: Controller, max_steps: int | None = None,
               observers: tuple[TrialObserver, ...] = ()) -> dict[str, torch.Tensor]:
    """Run until every env has finished its first episode; return the per-env records of that episode.

    Returns a dict of (num_envs,) float tensors (NaN where a quantity is undefined) for :data:`RECORD_KEYS`,
    plus ``finished`` (1 where the first episode ended within ``max_steps``), the start conditions
    ``start_distance_xy`` and ``start_height`` (the UAV relative to the deck target: horizontal distance and
    height above it [m]) and ``episode_s`` (length of the first episode [s]).
    """
    n = env.num_envs
    device = env.device
    max_steps = int(max_steps if max_steps is not None else int(env.max_episode_length) + 2)
    out = {k: torch.full((n,), float("nan"), device=device) for k in RECORD_KEYS}
    recorded = torch.zeros(n, dtype=torch.bool, device=device)
    obs = env.get_observations()
    d0 = obs["critic"][:, :3].to(device) / env.cfg.obs_scale_pos  # deck target minus UAV, world frame [m]
    out["start_distance_xy"] = d0[:, :2].norm(dim=1)
    out["start_height"] = -d0[:, 2]
    out["episode_s"] = torch.full((n,), float("nan"), device=device)
    controller.reset()
    for o in observers:
        o.start(env, obs)
    for step in range(max_steps):
        actions = controller(obs)
        obs, _, dones, _ = env.step(actions.to(device))
        controller.reset(dones)
        ep = env.last_episode
        new = ep["done"].bool() & ~recorded
        for o in observers:
            o.step(env, obs, ~(recorded | new))
        if bool(new.any()):
            for k in RECORD_KEYS:
                if k in ep:
                    out[k][new] = ep[k][new].float()
            out["episode_s"][new] = (step + 1) * env.cfg.sim.dt
            recorded |= new
            if bool(recorded.all()):
                break
    out["finished"] = recorded.float()
    for o in observers:
        o.finish(out)
    return out


def _mean(x: torch.Tensor) -> float | None:
    x = x[torch.isfinite(x)]
    return float(x.mean()) if x.numel() > 0 else None


FAILURE_MODES = ("crash_before_deck", "crash_after_deck", "out_of_range", "time_out_touched_deck",
                 "time_out_never_touched", "other")
"""How a trial that did not land ended: ground contact before / after its first deck contact, out of range, the
time-out after touching the deck without ever being within the success radius of the target (off-target or
bounced off), the time-out without any deck contact (hovering), or neither (non-finite state, unfinished)."""


def _flags(records: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
    return {k: (records[k].nan_to_num(0.0) > 0.5) for k in ("landed", "crashed", "out_of_range", "time_out",
                                                            "stayed_on_deck")}


def trial_outcomes(records: dict[str, torch.Tensor]) -> list[str]:
    """Per trial: ``landed``, or the first of :data:`FAILURE_MODES` that describes how it ended."""
    flag = _flags(records)
    touched = torch.isfinite(records["touchdown_speed"])  # recorded at the first deck contact
    masks = (("landed", flag["landed"]),
             ("crash_before_deck", flag["crashed"] & ~touched), ("crash_after_deck", flag["crashed"] & touched),
             ("out_of_range", flag["out_of_range"]),
             ("time_out_touched_deck", flag["time_out"] & touched),
             ("time_out_never_touched", flag["time_out"] & ~touched))
    hits = torch.stack([m for _, m in masks] + [torch.ones_like(flag["landed"])])  # "other" matches everything
    names = [name for name, _ in masks] + ["other"]
    return [names[i] for i in hits.int().argmax(dim=0).tolist()]  # argmax: the first match


PER_TRIAL_COLUMNS = ("outcome", "start_distance_xy", "start_height", "episode_s", "touchdown_speed",
                     "touchdown_error", "time_to_land", "final_distance")
"""Columns of ``trials.csv`` after scenario and trial index (units of :func:`run_trials`' records)."""


def per_trial_rows(records: dict[str, torch.Tensor]) -> list[dict[str, Any]]:
    """One dict per trial with :data:`PER_TRIAL_COLUMNS` (floats rounded to 1e-3; None where undefined)."""
    cols = {k: records[k].cpu().tolist() for k in PER_TRIAL_COLUMNS[1:]}
    return [{"outcome": o, **{k: (None if math.isnan(v[i]) else round(v[i], 3)) for k, v in cols.items()}}
            for i, o in enumerate(trial_outcomes(records))]


def trial_metrics(records: dict[str, torch.Tensor]) -> dict[str, Any]:
    """Aggregate per-trial records into the per-scenario entry of ``play.json``."""
    n = int(records["landed"].numel())
    flag = _flags(records)
    landed = flag["landed"]
    k = int(landed.sum())
    lo, hi = wilson_interval(k, n)
    unfinished = int(n - records["finished"].sum())
    outcomes = trial_outcomes(records)
    return {
        "trials": n,
        "successes": k,
        "success_rate": k / n if n else None,
        "success_ci95": [lo, hi],
        "crash_rate": int(flag["crashed"].sum()) / n if n else None,
        "out_of_range_rate": int(flag["out_of_range"].sum()) / n if n else None,
        "time_out_rate": int(flag["time_out"].sum()) / n if n else None,
        "stayed_on_deck_rate": int((flag["stayed_on_deck"] & landed).sum()) / k if k else None,
        "touchdown_error_m": _mean(records["touchdown_error"][landed]),
        "touchdown_speed_mps": _mean(records["touchdown_speed"][landed]),
        "time_to_land_s": _mean(records["time_to_land"][landed]),
        "final_distance_m": _mean(records["final_distance"]),
        "unfinished": unfinished,
        "failures": {mode: outcomes.count(mode) for mode in FAILURE_MODES},
    }


def evaluate(
    checkpoint: str | None,
    scenarios: list[str],
    trials: int = 100,
    seed: int = 0,
    device: str = "cpu",
    controller: str = "policy",
    env_overrides: dict[str, Any] | None = None,
    usd: str | None = None,
    usd_envs: int = 16,
    plot_dir: str | None = None,
    per_trial: dict[str, list[dict[str, Any]]] | None = None,
) -> dict[str, Any]:
    """Evaluate ``controller`` (default: the policy in ``checkpoint``) on each scenario; returns play.json's dict.

    ``per_trial``: if given, filled with scenario -> :func:`per_trial_rows` (what ``trials.csv`` holds).

    ``usd``: record the first ``usd_envs`` trials of each scenario to this stage (``<stem>_<scenario><ext>``
    when several scenarios run); ``plot_dir``: write ``<scenario>_paths.png`` per scenario and, for several
    scenarios, ``success_rates.png``.
    """
    from tasks import make_env

    if controller not in CONTROLLERS:
        raise ValueError(f"unknown controller {controller!r}; valid: {', '.join(CONTROLLERS)}")
    args = argparse.Namespace(checkpoint=checkpoint, device=device, seed=seed, controller=controller)
    if controller == "policy":
        if checkpoint is None:
            raise ValueError("the policy controller needs a checkpoint")
        args.checkpoint = load_checkpoint(checkpoint, map_location=device)  # load once for all scenarios
    result: dict[str, Any] = {
        "scenarios": {},
        "checkpoint": checkpoint,
        "controller": controller,
        "seed": seed,
        "trials": trials,
        "device": str(device),
        "trajectory_set": "heldout",
        "env_overrides": dict(env_overrides or {}),
    }
    check_usd(usd, usd_envs)
    for scenario in scenarios:
        torch.manual_seed(seed)
        env = make_env(scenario=scenario, num_envs=trials, device=device, seed=seed, trajectory_set="heldout",
                       heldout_seed=seed, **(env_overrides or {}))
        ctrl = CONTROLLERS[controller](args, env)
        observers: list[TrialObserver] = []
        if usd:
            stem, ext = os.path.splitext(usd)
            observers.append(UsdObserver(usd if len(scenarios) == 1 else f"{stem}_{scenario}{ext}", usd_envs))
        if plot_dir:
            observers.append(PlotObserver(os.path.join(plot_dir, f"{scenario}_paths.png"), 6,
                                          f"{controller} on {scenario} (held-out seed {seed})"))
        records = run_trials(env, ctrl, observers=tuple(observers))
        result["scenarios"][scenario] = trial_metrics(records)
        if per_trial is not None:
            per_trial[scenario] = per_trial_rows(records)
        close = getattr(env, "close", None)
        if callable(close):
            close()
    if plot_dir and len(scenarios) > 1:
        from tools.plots import plot_success_bars

        m = result["scenarios"]
        plot_success_bars(os.path.join(plot_dir, "success_rates.png"), list(m), [m[s]["success_rate"] for s in m],
                          [m[s]["success_ci95"] for s in m], f"{controller}: successful landings ({trials} trials)")
    return result


COLUMNS = (
    ("scenario", None), ("trials", "trials"), ("success", "successes"), ("95% CI", "success_ci95"),
    ("crash", "crash_rate"), ("out of range", "out_of_range_rate"), ("time out", "time_out_rate"),
    ("td error [m]", "touchdown_error_m"), ("td speed [m/s]", "touchdown_speed_mps"),
    ("time to land [s]", "time_to_land_s"),
)


def _fmt(key: str | None, value: Any) -> str:
    if value is None:
        return "-"
    if key == "success_ci95":
        return f"[{value[0]:.2f}, {value[1]:.2f}]"
    if isinstance(value, float):
        return f"{value:.2f}" if key.endswith("rate") else f"{value:.3f}"
    return str(value)


def markdown_table(result: dict[str, Any]) -> str:
    """The success table (one row per scenario) in Markdown."""
    lines = ["| " + " | ".join(c for c, _ in COLUMNS) + " |", "|" + "|".join("---" for _ in COLUMNS) + "|"]
    for name, m in result["scenarios"].items():
        cells = [name] + [_fmt(k, m.get(k)) for _, k in COLUMNS[1:]]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def failure_table(result: dict[str, Any]) -> str:
    """How the trials that did not land ended (:data:`FAILURE_MODES`), one row per scenario, in Markdown, under
    its heading line."""
    modes = " | ".join(m.replace("_", " ") for m in FAILURE_MODES)
    lines = ["Failed trials by how they ended:", "", f"| scenario | failed | {modes} |",
             "|" + "|".join("---" for _ in range(len(FAILURE_MODES) + 2)) + "|"]
    for name, m in result["scenarios"].items():
        lines.append(f"| {name} | {m['trials'] - m['successes']} | "
                     + " | ".join(str(m["failures"][k]) for k in FAILURE_MODES) + " |")
    return "\n".join(lines)


def write_outputs(result: dict[str, Any], out_dir: str,
                  per_trial: dict[str, list[dict[str, Any]]] | None = None) -> dict[str, str]:
    """Write play.json, play.md and play.csv (and trials.csv from ``per_trial``) into ``out_dir``; returns paths."""
    os.makedirs(out_dir, exist_ok=True)
    paths = {ext: os.path.join(out_dir, f"play.{ext}") for ext in ("json", "md", "csv")}
    if per_trial:
        paths["trials"] = os.path.join(out_dir, "trials.csv")
        with open(paths["trials"], "w", encoding="utf-8", newline="") as f:
            w = csv.writer(f)
            w.writerow(["scenario", "trial", *PER_TRIAL_COLUMNS])
            for name, rows in per_trial.items():
                for i, row in enumerate(rows):
                    w.writerow([name, i, *["" if row[k] is None else row[k] for k in PER_TRIAL_COLUMNS]])
    with open(paths["json"], "w", encoding="utf-8") as f:
        json.dump(result, f, indent=2)
        f.write("\n")
    with open(paths["md"], "w", encoding="utf-8") as f:
        f.write(markdown_table(result) + "\n\n" + failure_table(result) + "\n")
    keys = sorted({k for m in result["scenarios"].values() for k in m})
    with open(paths["csv"], "w", encoding="utf-8", newline="") as f:
        w = csv.writer(f)
        w.writerow(["scenario", *keys])
        for name, m in result["scenarios"].items():
            w.writerow([name, *[json.dumps(m.get(k)) if isinstance(m.get(k), (list, dict)) else m.get(k)
                                for k in keys]])
    return paths


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="play.py", description="Evaluate a landing controller on held-out trajectories.")
    p.add_argument("--checkpoint", default=None, help="full (model_<it>.pt) or small (policy_small.pt) checkpoint")
    p.add_argument("--controller", default="policy", help=f"one of {', '.join(CONTROLLERS)} (default policy)")
    p.add_argument("--scenarios", default="mdp",
                   help="comma-separated scenario names, or table2 / ablation (default mdp)")
    p.add_argument("--trials", type=int, default=100, help="trials (parallel envs) per scenario (default 100)")
    p.add_argument("--seed", type=int, default=0, help="env seed and held-out trajectory seed (default 0)")
    p.add_argument("--device", default="auto", help="torch device; auto = cuda:0 if available else cpu")
    p.add_argument("--out", default=None, help="output dir (default <checkpoint dir>/play)")
    p.add_argument("--episode_length_s", type=float, default=None, help="episode limit in s (env default)")
    p.add_argument("--env", nargs="+", default=[], metavar="KEY=VALUE",
                   help="LandingEnvCfg overrides of the evaluation envs, e.g. --env obs_frame=world (the frame "
                        "the policies before session 8 were trained in)")
    p.add_argument("--usd", default=None, help="record the first trials to this USD stage (.usdc, or .usda)")
    p.add_argument("--usd_envs", type=int, default=16, help="trials recorded with --usd (default 16)")
    p.add_argument("--plot", default=None, metavar="DIR", help="write landing-path and success-rate PNGs here")
    return p


def check_usd(usd: str | None, usd_envs: int) -> None:
    """ValueError naming ``--usd`` / ``--usd_envs`` when the stage path or the recorded-trial count is invalid."""
    if usd and os.path.splitext(usd)[1] not in (".usdc", ".usda", ".usd"):
        raise ValueError(f"--usd must end in .usdc, .usda or .usd (got {usd!r})")
    if usd_envs < 1:
        raise ValueError(f"--usd_envs must be >= 1 (got {usd_envs})")


def expand_scenarios(text: str) -> list[str]:
    """Comma-separated scenario names; ``table2`` (tasks.SCENARIOS) and ``ablation`` (tools.tables.ABLATION_ROWS)
    expand to their rows."""
    from tasks import SCENARIOS
    from tools.tables import ABLATION_ROWS

    groups = {"table2": list(SCENARIOS), "ablation": list(ABLATION_ROWS)}
    out: list[str] = []
    for name in (s.strip() for s in text.split(",")):
        for n in groups.get(name, [name] if name else []):
            if n not in out:
                out.append(n)
    return out


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    from tasks import LandingEnvCfg
    from tools.train import check_scenario, parse_overrides, resolve_device

    parser = build_parser()
    args = parser.parse_args(argv)
    if args.controller not in CONTROLLERS:
        parser.error(f"--controller {args.controller!r} is unknown; valid: {', '.join(CONTROLLERS)}")
    if args.controller == "policy":
        if not args.checkpoint:
            parser.error("--checkpoint is required for --controller policy")
        if not os.path.isfile(args.checkpoint):
            parser.error(f"--checkpoint: file not found: {args.checkpoint}")
    if args.trials < 1:
        parser.error(f"--trials must be >= 1 (got {args.trials})")
    args.scenarios = expand_scenarios(args.scenarios)
    if not args.scenarios:
        parser.error("--scenarios is empty")
    for name in args.scenarios:
        check_scenario(name, parser, "--scenarios")
    if args.episode_length_s is not None and not args.episode_length_s > 0:
        parser.error(f"--episode_length_s must be > 0 (got {args.episode_length_s})")
    args.env_overrides = parse_overrides(args.env, "--env", parser)
    if args.episode_length_s is not None:
        args.env_overrides["episode_length_s"] = args.episode_length_s
    try:
        LandingEnvCfg(**args.env_overrides).validate()
    except (TypeError, ValueError) as e:
        parser.error(f"--env: {e}")
    try:
        check_usd(args.usd, args.usd_envs)
    except ValueError as e:
        parser.error(str(e))
    args.device = resolve_device(args.device, parser)
    if args.out is None:
        base = os.path.dirname(os.path.abspath(args.checkpoint)) if args.checkpoint else os.getcwd()
        args.out = os.path.join(base, "play")
    return args


def main(argv: list[str] | None = None) -> dict[str, Any]:
    """CLI entry point: evaluate, print the Markdown table, write the outputs; returns play.json's dict."""
    args = parse_args(argv)
    result = evaluate(args.checkpoint, args.scenarios, trials=args.trials, seed=args.seed, device=args.device,
                      controller=args.controller, env_overrides=args.env_overrides, usd=args.usd,
                      usd_envs=args.usd_envs, plot_dir=args.plot, per_trial=(per_trial := {}))
    paths = write_outputs(result, args.out, per_trial)
    print(markdown_table(result))
    print("\n" + failure_table(result))
    print(f"\n[play] wrote {paths['json']}")
    return result


if __name__ == "__main__":
    main()
