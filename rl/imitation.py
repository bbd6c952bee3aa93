"""Behaviour cloning (DAgger) of a teacher controller into the actor, before RL (``uav-warp-train --teacher ...``).

A teacher (a controller of :data:`rl.evaluate.CONTROLLERS` other than ``policy``; the gated Lee-EKF baseline)
flies the training env on the same corrupted ``policy`` observation the actor gets. Each cloning iteration:

1. for ``steps_per_iteration`` control steps in every env (episodes reset as in training) the teacher computes its
   action and the actor its deterministic mean. Who flies is drawn per episode: at each episode start the teacher
   with probability ``beta``, else the actor (DAgger: the teacher labels the states the actor itself reaches; it
   is told the applied action, so that its filter predicts with the thrust the rotors really got). ``beta`` falls
   linearly from 1 to ``teacher_share_final`` over ``teacher_decay_iterations`` and stays there. The actor's
   observation normaliser is updated with every observation, and its recurrent state runs on into the next chunk;
2. the actor's deterministic (tanh-bounded) mean is fitted to the teacher's actions in [-1, 1] by mean squared
   error over the chunk, ``epochs`` Adam steps, back-propagating through time over the chunk (an LSTM actor is
   unrolled step by step from its state at the chunk's start; the state is zeroed after every episode end, as
   rsl_rl does in its rollouts).

Why the mixture: plain behaviour cloning (``teacher_share_final = 1``) fits the teacher's own state distribution
only, and the actor drifts off it; with ``teacher_share_final = 0`` the actor is fitted to its own failures alone
and forgets the nominal landings. Keeping the teacher on a share of the episodes keeps whole nominal landings in
every chunk (docs/recipes/robust.md).

RL then starts from the cloned actor: :attr:`ImitationCfg.action_std` sets the std its rollouts explore with, and
:attr:`ImitationCfg.critic_warmup` trains only the (fresh) critic for the first RL iterations (:class:`CriticWarmup`),
so that the first policy updates use a value function of the cloned policy instead of a random one.

With :attr:`ImitationCfg.rl_coef` > 0 the teacher also stays in the RL loss: :class:`TeacherLabelEnv` runs it
beside the policy on every rollout step (it flies nothing; it is told the applied action) and stores its action as
the observation group :data:`TEACHER_GROUP`, and the loss term :class:`ImitationTerm` adds ``rl_coef * MSE(actor
mean, teacher action)`` to every PPO mini-batch (DAgger on the RL policy's own states, weighed against the policy
gradient).
``rl_coef_decay_iterations`` fades it out after the warm-up. ``iterations = 0`` skips the cloning, e.g. to run RL
with the term from an ``--init_from`` clone.
"""

from __future__ import annotations

import math
import time
from typing import Any, Callable

import torch
from rsl_rl.models import MLPModel

from rl.algorithm import LossTerm, UpdateCallback, require_extension_points
from rl.env_wrapper import VecEnvWrapper
from rl.imitation_cfg import ImitationCfg, imitation_cfg  # noqa: F401 - re-exported
from rl.runner import detached_copy
from uav_warp.control.planner import PlannerParams

TEACHER_GROUP = "teacher"
"""Observation group :class:`TeacherLabelEnv` adds: the teacher's action (N, 4) in [-1, 1] for the ``policy``
observation of the same step. No model reads it (``obs_groups`` name ``policy`` and ``critic`` only); rsl_rl's
rollout storage keeps it with the other groups, which is how the labels reach the update."""


def make_teacher(env, teacher: str, planner: PlannerParams | None = None, graphed: bool | None = None):
    """The controller ``teacher`` (a name of :data:`rl.evaluate.CONTROLLERS`, not ``policy``) for ``env``;
    ``planner`` replaces a Lee-EKF teacher's planner parameters (:meth:`ImitationCfg.planner_params`); ``graphed``:
    on static buffers, its calls replayed as CUDA graphs on a CUDA device (:class:`rl.teacher_graph.GraphedTeacher`;
    None: on where ``env`` runs on a CUDA device)."""
    from rl.evaluate import CONTROLLERS, lee_ekf_controller

    if planner is None:
        ctrl = CONTROLLERS[teacher](env, None, str(env.device))
    else:
        mode = teacher.split(":", 1)[1] if ":" in teacher else "naive"
        ctrl = lee_ekf_controller(env, mode, planner_params=planner)
    if graphed is None:
        graphed = torch.device(env.device).type == "cuda"
    if graphed:
        from rl.teacher_graph import GraphedTeacher

        return GraphedTeacher(ctrl)
    return ctrl


def _mask(hidden, keep: torch.Tensor):
    """Zero the recurrent state of the envs where ``keep`` is 0 (not in place: the graph needs the old one)."""
    k = keep[None, :, None]
    return tuple(h * k for h in hidden) if isinstance(hidden, tuple) else hidden * k


def sequence_means(actor, obs: list, dones: torch.Tensor, hidden) -> torch.Tensor:
    """The actor's deterministic means (T, N, A) over a chunk of observations (T TensorDicts), with gradients.

    Recurrent actors are unrolled from ``hidden`` (their state before the chunk's first step; None: zeros),
    zeroing the state after each step where ``dones`` (T, N) is set; feed-forward actors see each step alone.
    """
    if not getattr(actor, "is_recurrent", False):
        return torch.stack([actor(o) for o in obs])
    out = []
    h = hidden
    for t, o in enumerate(obs):
        latent = MLPModel.get_latent(actor, o)  # group selection and normalisation, without the RNN's own state
        y, h = actor.rnn.rnn(latent.unsqueeze(0), h)
        out.append(actor.distribution.deterministic_output(actor.mlp(y.squeeze(0))))
        h = _mask(h, 1.0 - dones[t].float())
    return torch.stack(out)


def set_action_std(actor, std: float) -> None:
    """Set the actor distribution's (state-independent) std to ``std`` in every action dimension."""
    dist = actor.distribution
    with torch.no_grad():
        if getattr(dist, "std_type", "scalar") == "log":
            dist.log_std_param.fill_(math.log(std))
        else:
            dist.std_param.fill_(std)


def clone_teacher(actor, env, cfg: ImitationCfg, log: Callable[[str], None] = print) -> dict[str, Any]:
    """Fit ``actor`` (an rsl_rl ``MLPModel`` / ``RNNModel`` with a distribution) to ``cfg.teacher`` flying ``env``
    (the raw :class:`tasks.landing.LandingEnv`); returns the cloning's figures. Leaves ``env`` reset, the actor's
    recurrent state cleared and its std at ``cfg.action_std``."""
    cfg.validate()
    device = env.device
    teacher = make_teacher(env, cfg.teacher, cfg.planner_params(), cfg.graph_teacher)
    optimizer = torch.optim.Adam([p for p in actor.parameters() if p.requires_grad], lr=cfg.learning_rate)
    obs = env.reset()
    teacher.reset()
    actor.reset()
    losses: list[float] = []
    counts: list[tuple[float, float, float]] = []  # (episodes, landed, safe) ended per iteration
    n = env.num_envs
    decay, final = cfg.teacher_decay_iterations, float(cfg.teacher_share_final)
    teacher_flies = torch.ones(n, 1, dtype=torch.bool, device=device)  # the pilot of each env's episode
    t0 = time.time()
    for it in range(cfg.iterations):
        beta = final + (1.0 - final) * max(0.0, 1.0 - it / decay) if decay > 0 else final
        hidden = detached_copy(actor.get_hidden_state(), device)
        chunk, targets, dones = [], [], []
        ended = torch.zeros(6, device=device)  # episodes, landed, safe: actor-flown envs, then teacher-flown ones
        with torch.no_grad():
            for _ in range(cfg.steps_per_iteration):
                label = teacher(obs).float().clamp(-1.0, 1.0)
                actor.update_normalization(obs)
                own = actor(obs)  # deterministic mean; carries the actor's recurrent state along
                action = torch.where(teacher_flies, label, own.clamp(-1.0, 1.0))
                if beta < 1.0:
                    teacher.applied(action)
                chunk.append(obs)
                targets.append(label)
                obs, _, done, _ = env.step(action)
                done = done.bool()
                rec = env.last_episode
                for k, who in enumerate((~teacher_flies[:, 0], teacher_flies[:, 0])):
                    d = done & who
                    ended[3 * k:3 * k + 3] += torch.stack([d.sum(), (d & rec["landed"]).sum(),
                                                           (d & rec["safe_landing"]).sum()])
                dones.append(done)
                teacher.reset(done)
                actor.reset(done)
                redraw = torch.rand(n, device=device) < beta  # the pilot of each new episode
                teacher_flies = torch.where(done[:, None], redraw[:, None], teacher_flies)
        target = torch.stack(targets)
        done_t = torch.stack(dones)
        for _ in range(cfg.epochs):
            loss = torch.nn.functional.mse_loss(sequence_means(actor, chunk, done_t, hidden), target)
            optimizer.zero_grad()
            loss.backward()
            torch.nn.utils.clip_grad_norm_(actor.parameters(), 1.0)
            optimizer.step()
        losses.append(loss.detach().item())  # host syncs once per cloning iteration, outside the env step
        counts.append(tuple(ended.tolist()))
        if it == 0 or (it + 1) % 10 == 0 or it + 1 == cfg.iterations:
            log(f"[bc] {it + 1}/{cfg.iterations} action mse {losses[-1]:.5f}; teacher flies "
                f"{teacher_flies.float().mean().item():.2f} of the envs (p {beta:.2f} per new episode); "
                f"last 10 iterations: {_rates(counts[-10:], 0)} (actor), {_rates(counts[-10:], 3)} (teacher)")
    if cfg.action_std is not None:
        set_action_std(actor, float(cfg.action_std))
    env.reset()
    actor.reset()
    e, lnd, sf = _window(counts[-10:], 0)
    te, tl, ts = _window(counts[-10:], 3)
    return {
        **cfg.to_dict(),
        "env_steps": cfg.iterations * cfg.steps_per_iteration * n,
        "wall_time_s": time.time() - t0,
        "action_mse_first": losses[0],
        "action_mse_last": losses[-1],
        "actor_episodes_last_10": int(e),
        "actor_success_rate_last_10": lnd / e if e else None,
        "actor_safe_landing_rate_last_10": sf / e if e else None,
        "teacher_episodes_last_10": int(te),
        "teacher_success_rate_last_10": tl / te if te else None,
        "teacher_safe_landing_rate_last_10": ts / te if te else None,
    }


def _window(counts, i0: int) -> tuple[float, float, float]:
    """(episodes, landed, safe) summed over ``counts`` for the pilot whose columns start at ``i0``."""
    e, lnd, sf = (sum(c[i] for c in counts) for i in range(i0, i0 + 3))
    return e, lnd, sf


def _rates(counts, i0: int) -> str:
    e, lnd, sf = _window(counts, i0)
    return f"{int(e)} episodes, landed {lnd / max(e, 1):.3f}, safe {sf / max(e, 1):.3f}"


class CriticWarmup(UpdateCallback):
    """The next ``updates`` policy updates train only the critic (:attr:`rl.algorithm.LandingPPO.critic_only`): RL
    from a cloned actor first fits a value function of the cloned policy."""

    def __init__(self, updates: int) -> None:
        self.left = max(0, int(updates))

    def on_update_start(self, alg) -> None:
        if self.left > 0:
            self.left -= 1
            alg.critic_only = True


class TeacherLabelEnv(VecEnvWrapper):
    """The training env with the teacher's action for every observation, as the observation group
    :data:`TEACHER_GROUP`.

    The teacher flies nothing: at each step it is told the action the policy applied
    (:meth:`~uav_warp.control.controller.LeeEkfController.applied`), its state is reset with the env's, and it
    computes its action for the new ``policy`` observation. All of it runs on the env's device, with no host sync.

    Args:
        env: The raw landing env (the teacher is built on its config).
        teacher: Controller name of :data:`rl.evaluate.CONTROLLERS` (not ``policy``).
        planner: The teacher planner's parameters (:meth:`ImitationCfg.planner_params`; None: its defaults).
        graphed: Run the teacher on :class:`rl.teacher_graph.GraphedTeacher` (``ImitationCfg.graph_teacher``; None:
            on a CUDA device).
    """

    def __init__(self, env, teacher: str, planner: PlannerParams | None = None, graphed: bool | None = None) -> None:
        super().__init__(env)
        self.teacher = make_teacher(env, teacher, planner, graphed)
        self._obs = None  # the last observation, labelled

    def _labelled(self, obs):
        obs[TEACHER_GROUP] = self.teacher(obs).float().clamp(-1.0, 1.0)
        self._obs = obs
        return obs

    def restart_teacher(self) -> None:
        """The env was driven or restored past this wrapper (cloning, ``load_state_dict``): the teacher restarts
        and labels the env's current observation at the next :meth:`get_observations`."""
        self._obs = None

    def load_state_dict(self, state) -> None:
        self.env.load_state_dict(state)
        self.restart_teacher()

    def get_observations(self):
        """The current observation with its label (computed once per step: the teacher's filter advances with
        every call)."""
        if self._obs is None:
            self.teacher.reset()
            self._labelled(self.env.get_observations())
        return self._obs.clone()

    def reset(self):
        obs = self.env.reset()
        self.teacher.reset()
        return self._labelled(obs)

    def step(self, actions: torch.Tensor):
        self.teacher.applied(actions)
        obs, rewards, dones, extras = self.env.step(actions)
        self.teacher.reset(dones.bool())
        return self._labelled(obs), rewards, dones, extras


def rl_coef_at(cfg: ImitationCfg, update: int) -> float:
    """Weight of the imitation term at RL update ``update`` (0-based, counted from the run's first iteration):
    ``rl_coef`` through the critic warm-up, then falling linearly to 0 over ``rl_coef_decay_iterations``."""
    k = update - cfg.critic_warmup
    if cfg.rl_coef_decay_iterations <= 0 or k <= 0:
        return float(cfg.rl_coef)
    return float(cfg.rl_coef) * max(0.0, 1.0 - k / cfg.rl_coef_decay_iterations)


class ImitationTerm(LossTerm, UpdateCallback):
    """The imitation term of the RL loss, ``imitation``: the mean squared error between the actor's mean (the
    update's own forward pass; tanh-bounded, unshifted under RPO) and the teacher's actions stored with the
    observations (group :data:`TEACHER_GROUP`), weighted by :func:`rl_coef_at` of the update (set at each update's
    start; each update's losses gain ``imitation_coef``). ``first_update``: the iteration the run starts at (a
    resumed run continues the schedule)."""

    name = "imitation"
    obs_groups = (TEACHER_GROUP,)

    def __init__(self, cfg: ImitationCfg, first_update: int = 0) -> None:
        self.cfg = cfg
        self.updates = int(first_update)
        self.coef = rl_coef_at(cfg, self.updates)

    def __call__(self, alg, batch) -> torch.Tensor:
        labels = self.samples(alg, batch, batch.observations[TEACHER_GROUP])
        mean = alg.actor.output_mean
        return torch.nn.functional.mse_loss(mean, labels.to(mean.dtype))

    def on_update_start(self, alg) -> None:
        self.coef = rl_coef_at(self.cfg, self.updates)
        self.updates += 1

    def on_update_end(self, alg, losses: dict[str, float]) -> None:
        losses["imitation_coef"] = self.coef


def add_imitation(alg, cfg: ImitationCfg, first_update: int = 0) -> None:
    """Give ``alg`` (a :class:`rl.algorithm.LandingPPO`) the teacher's parts of RL in a run whose first update is
    ``first_update``: the critic warm-up (:class:`CriticWarmup`, what is left of ``cfg.critic_warmup``) and, with
    ``cfg.rl_coef`` > 0, the imitation term (:class:`ImitationTerm`; the rollouts must come from a
    :class:`TeacherLabelEnv`)."""
    require_extension_points(alg, "the teacher's critic warm-up and imitation term")
    if cfg.critic_warmup - first_update > 0:
        alg.callbacks.append(CriticWarmup(cfg.critic_warmup - first_update))
    if cfg.rl_coef > 0.0:
        term = ImitationTerm(cfg, first_update)
        alg.loss_terms.append(term)
        alg.callbacks.append(term)


__all__ = ["CriticWarmup", "ImitationCfg", "ImitationTerm", "TEACHER_GROUP", "TeacherLabelEnv", "add_imitation",
           "clone_teacher", "imitation_cfg", "rl_coef_at", "sequence_means", "set_action_std"]
