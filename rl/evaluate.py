"""Evaluate a trained policy or the Lee-EKF baseline on seeded held-out trials (what ``uav-warp-play`` runs).

For each scenario :func:`evaluate` builds ``make_env(scenario, num_envs=trials, trajectory_set="heldout",
heldout_seed=seed, seed=seed)`` — with the env configuration stored in the policy's checkpoint, so that it
observes, flies and is scaled as it was trained — and runs the deterministic controller (Gaussian mean;
recurrent state reset at every episode boundary) until every env has finished its first episode: ``trials``
independent trials. A trial succeeds if the UAV lands on the deck before any crash or out-of-range.

Controllers: :data:`CONTROLLERS` maps names to factories ``(env, checkpoint, device) -> Controller``
(``policy``: a checkpoint; ``lee_ekf`` / ``lee_ekf:naive``: every frame is a measurement, like the reference
baseline; ``lee_ekf:gated``: empty frames and chi-square outliers skipped).
"""

from __future__ import annotations

import json
import os
from collections.abc import Callable
from typing import Any

import torch

from rl.checkpoint import build_actor, load_checkpoint, require_agent_cfg
from rl.hidden_state import zero_done_states
from tasks import LandingEnvCfg, make_env
from tasks.evaluation import Controller, TrialObserver, per_trial_rows, run_trials, trial_metrics
from tasks.evaluation.observers import PlotObserver, UsdObserver, VideoObserver
from tasks.scenarios import expand_scenarios
from uav_warp.config import apply_overrides
from uav_warp.rng import check_seed

EVAL_FIELDS = ("num_envs", "seed", "scenario", "sensors", "dynamics", "wind", "trajectory_set", "heldout_seed",
               "heldout_count")
"""Env fields an evaluation sets itself (the scenario sets the sensors, the airframe draw and the wind); every other
field comes from the checkpoint's stored env config."""


class PolicyController:
    """A trained rsl_rl actor (deterministic mean action) from :func:`rl.checkpoint.load_checkpoint`'s dict."""

    def __init__(self, checkpoint: dict, env, device: str | torch.device) -> None:
        self.checkpoint = require_agent_cfg(checkpoint)
        self.actor = build_actor(checkpoint["agent_cfg"], env.get_observations().to(device), env.num_actions, device,
                                 checkpoint["actor_state_dict"])
        self.device = device

    def reset(self, dones: torch.Tensor | None = None) -> None:
        zero_done_states(self.actor, dones)

    def __call__(self, obs) -> torch.Tensor:
        return self.actor(obs.to(self.device))


def lee_ekf_controller(env, mode: str = "naive", planner_params=None) -> Controller:
    """The Lee-EKF baseline for ``env``: its airframe, policy-observation layout, control period and noise ratio
    (with a per-env noise range, the range's top: the filter then accepts the noisiest env's frames);
    ``planner_params`` (a :class:`uav_warp.control.planner.PlannerParams`) replaces the planner's defaults.
    ``mode="privileged"``: the same controller on the clean, undelayed state (the critic group's first columns; no
    sensor fault reaches it), a teacher or an upper bound rather than a baseline a vehicle could fly.
    ``"adaptive"`` / ``"privileged_adaptive"``: ``gated`` / ``privileged`` with the disturbance observer
    (:data:`DISTURBANCE_TAU`; wind, mass and thrust errors). ``"adaptive_delay"``: ``adaptive`` told each env's true
    observation delay (:meth:`tasks.landing.LandingEnv.observation_delay`), which it predicts across: a teacher
    that knows the latency (the allweather recipe's), not a baseline."""
    from uav_warp.control import LeeEkfController

    if mode not in LEE_EKF_MODES:
        raise ValueError(f"Lee-EKF mode must be one of {', '.join(LEE_EKF_MODES)} (got {mode!r})")
    sensors = env.cfg.sensors
    noise = sensors.noise_s if sensors.noise_s_range is None else float(sensors.noise_s_range[1])
    group = "policy"
    tau, delay = None, {}
    if mode == "adaptive_delay" and env.max_observation_delay > 0:
        delay = {"delay": env.observation_delay, "max_delay": env.max_observation_delay}
    if "adaptive" in mode:
        tau = DISTURBANCE_TAU
        mode = "privileged" if mode == "privileged_adaptive" else "gated"
    if mode == "privileged":
        mode, group, noise = "naive", "critic", 0.0
    return LeeEkfController(env.cfg.quadrotor, env.obs_layouts["policy"], env.num_envs, env.device, mode=mode,
                            dt=env.cfg.sim.dt, noise_ratio=noise, planner_params=planner_params, obs_group=group,
                            disturbance_tau=tau, **delay)


LEE_EKF_MODES = ("naive", "gated", "privileged", "adaptive", "privileged_adaptive", "adaptive_delay")
"""Modes of :func:`lee_ekf_controller` (controller names ``lee_ekf:<mode>``)."""
DISTURBANCE_TAU = 0.5
"""Time constant [s] of the adaptive modes' disturbance observer."""


ControllerFactory = Callable[[Any, "dict | None", str], Controller]

CONTROLLERS: dict[str, ControllerFactory] = {
    "policy": lambda env, ckpt, device: PolicyController(ckpt, env, device),
    "lee_ekf": lambda env, ckpt, device: lee_ekf_controller(env, "naive"),
    "lee_ekf:naive": lambda env, ckpt, device: lee_ekf_controller(env, "naive"),
    "lee_ekf:gated": lambda env, ckpt, device: lee_ekf_controller(env, "gated"),
    "lee_ekf:privileged": lambda env, ckpt, device: lee_ekf_controller(env, "privileged"),
    "lee_ekf:adaptive": lambda env, ckpt, device: lee_ekf_controller(env, "adaptive"),
    "lee_ekf:privileged_adaptive": lambda env, ckpt, device: lee_ekf_controller(env, "privileged_adaptive"),
    "lee_ekf:adaptive_delay": lambda env, ckpt, device: lee_ekf_controller(env, "adaptive_delay"),
}
"""Controller name -> factory ``(env, checkpoint dict or None, device) -> Controller``."""


def stored_env_overrides(stored: dict | None, overrides: dict[str, Any] | None = None,
                         log: Callable[[str], None] = print) -> dict[str, Any]:
    """The env overrides that rebuild a checkpoint's training env for evaluation.

    ``stored``: the checkpoint's env config dict (``None``: none stored). Evaluation fields (:data:`EVAL_FIELDS`) are
    dropped; fields the stored config lacks (an older format) take today's default, and ``overrides`` (``--env``)
    replace stored values. Every default taken and every override of a different stored value is reported through
    ``log``, so that an evaluation never differs silently from how the policy was trained.
    """
    overrides = dict(overrides or {})
    fixed = sorted(set(overrides) & set(EVAL_FIELDS))
    if fixed:
        raise ValueError(f"env option(s) {fixed} are set by the evaluation itself (trials, seed and scenarios choose "
                         "them); remove them from the overrides")
    if stored is None:
        if overrides:
            log(f"[play] env overrides (the checkpoint stores no env config): {_fmt(overrides)}")
        return overrides
    defaults = LandingEnvCfg().to_dict()
    out: dict[str, Any] = {}
    for key, value in stored.items():
        if key in EVAL_FIELDS:
            continue
        if key not in defaults:
            log(f"[play] the checkpoint's env config has {key}={value!r}, which this version does not know: ignored")
            continue
        out[key] = value
    for key in defaults:
        if key not in EVAL_FIELDS and key not in stored and key not in overrides:
            log(f"[play] the checkpoint's env config has no {key!r} (an older format): using the default "
                f"{key}={defaults[key]!r}")
    for key, value in overrides.items():
        if isinstance(value, dict) and isinstance(out.get(key), dict):
            value = {**out[key], **value}  # a nested override changes only the fields it names
        if key in stored and _normal(stored[key]) != _normal(value):
            log(f"[play] override: {key}={value!r} (the checkpoint was trained with {key}={stored[key]!r})")
        out[key] = value
    return out


def _normal(value):
    """JSON-like normal form (dataclasses as dicts, tuples as lists) for comparing stored and given values."""
    import dataclasses

    if dataclasses.is_dataclass(value):
        value = dataclasses.asdict(value)
    return json.loads(json.dumps(value, default=str))


def _fmt(d: dict) -> str:
    return " ".join(f"{k}={v!r}" for k, v in d.items())


def evaluate(
    checkpoint: str | dict | None,
    scenarios: list[str] | str,
    trials: int = 100,
    seed: int = 0,
    device: str = "cpu",
    controller: str = "policy",
    env_overrides: dict[str, Any] | None = None,
    usd: str | None = None,
    usd_envs: int = 16,
    plot_dir: str | None = None,
    video: str | None = None,
    video_trials: int = 4,
    per_trial: dict[str, list[dict[str, Any]]] | None = None,
    log: Callable[[str], None] = print,
    progress: Callable[[str, int, int], None] | None = None,
    env_cache: TrialEnvCache | None = None,
) -> dict[str, Any]:
    """Evaluate ``controller`` (default: the policy in ``checkpoint``) on each scenario; returns play.json's dict.

    ``checkpoint``: a file, or a dict of the form :func:`rl.checkpoint.load_checkpoint` returns (a policy held in
    memory, e.g. by a running training: see :mod:`rl.periodic_eval`).

    ``scenarios``: names, or one string as ``--scenarios`` takes it (comma-separated, or a group such as
    ``table2``). ``trials`` >= 1 and ``seed`` in [0, 2**31 - 1] are checked first (``ValueError`` naming them).
    ``per_trial``: if given, filled with scenario -> per-trial rows (what ``trials.csv`` holds).
    ``usd``: record the first ``usd_envs`` trials of each scenario to this stage (``<stem>_<scenario><ext>``
    when several scenarios run); ``plot_dir``: write ``<scenario>_paths.png`` per scenario and, for several
    scenarios, ``success_rates.png``; ``video``: an animation (``.gif``, or ``.mp4`` with ffmpeg) of the first
    ``video_trials`` trials, ``<stem>_<scenario><ext>`` when several scenarios run. ``log`` receives notes on the
    env configuration, ``progress(scenario, done, total)`` the number of finished trials. ``env_cache``: keep each
    scenario's env for the next call with the same settings (:class:`TrialEnvCache`; the same trials, built once).
    """
    if controller not in CONTROLLERS:
        raise ValueError(f"unknown controller {controller!r}; valid: {', '.join(CONTROLLERS)}")
    if isinstance(scenarios, str):  # "mdp" or "mdp,flicker_0.3" or "table2", as on the command line
        scenarios = expand_scenarios(scenarios)
    if isinstance(trials, bool) or not isinstance(trials, int) or trials < 1:
        raise ValueError(f"trials must be an int >= 1 (got {trials!r})")
    check_seed(seed, "seed")
    check_usd(usd, usd_envs)
    check_video(video, video_trials)
    ckpt = None
    overrides = dict(env_overrides or {})
    if controller == "policy":
        if checkpoint is None:
            raise ValueError("the policy controller needs a checkpoint")
        # loaded once for all scenarios
        ckpt = checkpoint if isinstance(checkpoint, dict) else load_checkpoint(checkpoint, map_location=device)
        overrides = stored_env_overrides(ckpt["env_cfg"], overrides, log)
    apply_overrides(LandingEnvCfg(), overrides)  # a wrong key or type fails before any env is built
    result: dict[str, Any] = {
        "scenarios": {},
        "checkpoint": ckpt["path"] if controller == "policy" else checkpoint,  # the file read (a run folder's pick)
        "controller": controller,
        "seed": seed,
        "trials": trials,
        "device": str(device),
        "trajectory_set": "heldout",
        "env_overrides": dict(env_overrides or {}),
    }
    for scenario in scenarios:
        if env_cache is not None:
            env = env_cache.env(scenario, trials, seed, device, overrides)
        else:
            env = trial_env(scenario, trials, seed, device, overrides)
        ctrl = CONTROLLERS[controller](env, ckpt, device)
        observers: list[TrialObserver] = []
        if usd:
            stem, ext = os.path.splitext(usd)
            observers.append(UsdObserver(usd if len(scenarios) == 1 else f"{stem}_{scenario}{ext}", usd_envs))
        if plot_dir:
            shown = min(6, trials)
            observers.append(PlotObserver(os.path.join(plot_dir, f"{scenario}_paths.png"), shown,
                                          f"{controller} on {scenario}: the first {shown} of {trials} trials "
                                          f"(held-out seed {seed})"))
        if video:
            stem, ext = os.path.splitext(video)
            shown = min(video_trials, trials)
            observers.append(VideoObserver(video if len(scenarios) == 1 else f"{stem}_{scenario}{ext}", shown,
                                           f"{controller} on {scenario}: the first {shown} of {trials} trials "
                                           f"(held-out seed {seed})"))
        report = (lambda done, total, s=scenario: progress(s, done, total)) if progress else None
        records = run_trials(env, ctrl, observers=tuple(observers), progress=report)
        result["scenarios"][scenario] = trial_metrics(records)
        if per_trial is not None:
            per_trial[scenario] = per_trial_rows(records)
    if plot_dir and len(scenarios) > 1:
        from tasks.evaluation.plots import plot_success_bars

        m = result["scenarios"]
        plot_success_bars(os.path.join(plot_dir, "success_rates.png"), list(m), [m[s]["success_rate"] for s in m],
                          [m[s]["success_ci95"] for s in m], f"{controller}: successful landings ({trials} trials)")
    return result


def trial_env(scenario: str, trials: int, seed: int, device: str, overrides: dict[str, Any]):
    """The env of one scenario's ``trials`` held-out trials of ``seed`` (torch seeded first, as every evaluation)."""
    torch.manual_seed(seed)
    return make_env(scenario=scenario, num_envs=trials, device=device, seed=seed, trajectory_set="heldout",
                    heldout_seed=seed, **overrides)


class TrialEnvCache:
    """Trial envs kept between evaluations of the same settings (a training run's validations,
    :mod:`rl.periodic_eval`): each is built once, its state right after construction kept
    (:meth:`tasks.landing.LandingEnv.state_dict`, a host copy) and restored before every later use, so that every
    evaluation flies the trials a freshly built env gives, without building the Newton model and capturing the step
    graph again."""

    def __init__(self) -> None:
        self._envs: dict[tuple, tuple[Any, dict]] = {}

    def __len__(self) -> int:
        return len(self._envs)

    def env(self, scenario: str, trials: int, seed: int, device: str, overrides: dict[str, Any]):
        """The env :func:`trial_env` builds for these settings, in its initial state."""
        key = (scenario, trials, seed, str(device), json.dumps(overrides, sort_keys=True, default=str))
        kept = self._envs.get(key)
        if kept is None:
            env = trial_env(scenario, trials, seed, device, overrides)
            self._envs[key] = (env, env.state_dict())
            return env
        env, state = kept
        torch.manual_seed(seed)
        env.load_state_dict(state)
        return env

    def prepare(self, env_cfg: dict[str, Any] | None, scenarios: list[str], trials: int, seed: int,
                device: str) -> None:
        """Build the envs that :func:`evaluate` of a policy trained with ``env_cfg`` (its checkpoint's stored env
        config) will ask this cache for, ahead of the first evaluation."""
        overrides = stored_env_overrides(env_cfg, None, log=lambda msg: None)
        for scenario in scenarios:
            self.env(scenario, trials, seed, device, overrides)


def check_video(video: str | None, video_trials: int) -> None:
    """ValueError naming ``--video`` / ``--video_trials`` when the animation path or the trial count is invalid."""
    if video and os.path.splitext(video)[1] not in (".gif", ".mp4"):
        raise ValueError(f"--video must end in .gif or .mp4 (got {video!r})")
    if video and video.endswith(".mp4"):
        from matplotlib import animation

        if not animation.FFMpegWriter.isAvailable():
            raise ValueError(f"--video {video!r}: writing .mp4 needs ffmpeg on the PATH; use a .gif")
    if not 1 <= video_trials <= 8:
        raise ValueError(f"--video_trials must be in [1, 8] (got {video_trials})")


def check_usd(usd: str | None, usd_envs: int) -> None:
    """ValueError naming ``--usd`` / ``--usd_envs`` when the stage path or the recorded-trial count is invalid."""
    if usd and os.path.splitext(usd)[1] not in (".usdc", ".usda", ".usd"):
        raise ValueError(f"--usd must end in .usdc, .usda or .usd (got {usd!r})")
    if usd_envs < 1:
        raise ValueError(f"--usd_envs must be >= 1 (got {usd_envs})")


__all__ = ["CONTROLLERS", "EVAL_FIELDS", "PolicyController", "TrialEnvCache", "check_usd", "check_video", "evaluate",
           "lee_ekf_controller", "stored_env_overrides", "trial_env"]
