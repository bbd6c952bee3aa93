"""Agent configurations for the landing task, as rsl_rl 5.5 ``OnPolicyRunner`` config dicts.

Five algorithms (the reference paper's ablation), differing only in what the ablation is about:

==============  =========  ==================  ================================  ====================
name            algorithm  actor               critic                            role
==============  =========  ==================  ================================  ====================
``ppo``         PPO        MLP on ``policy``   MLP on ``policy`` (symmetric)     baseline
``rpo``         RPO        MLP on ``policy``   MLP on ``policy`` (symmetric)     + mean perturbation
``rpo_critic``  RPO        MLP on ``policy``   MLP on ``critic`` (asymmetric)    + privileged critic
``rpo_lstm``    RPO        LSTM on ``policy``  MLP on ``policy`` (symmetric)     + memory
``rpo_full``    RPO        LSTM on ``policy``  MLP on ``critic`` (asymmetric)    RPO-LSTM (default)
==============  =========  ==================  ================================  ====================

Everything else (rollout length, PPO hyper-parameters, network sizes, std initialisation, the tanh-bounded
mean) is shared, so a difference in results is attributable to the ablated component. One exception:
``ppo`` clamps its action std at 0.3 instead of 1e-3 (:data:`PPO_STD_RANGE`), without which its std
collapses and the baseline hovers; RPO's mean shift keeps the std well above either floor.

Environment observation groups (``tasks.make_env``): ``policy`` (13, possibly corrupted by the scenario) and
``critic`` (23, always the true state plus privileged extras). ``obs_groups`` maps rsl_rl's observation sets
``actor``/``critic`` to these groups.

The actor's Gaussian mean is ``tanh``-bounded through :class:`rl.distributions.BoundedGaussianDistribution`
(or its RPO subclass): rsl_rl's models have no output-activation option, but the distribution owns the map from
head output to action distribution, including the exported deterministic head. Note on the recurrent actor:
rsl_rl's ``RNNModel`` is ``normaliser -> LSTM -> MLP head -> Gaussian``; the reference method's
"MLP -> LSTM -> Gaussian" puts an MLP encoder before the LSTM. We use the stock ``RNNModel`` (the LSTM reads the
13-dim observation directly and the MLP head follows it) so that checkpoints, ``get_inference_policy`` and
JIT/ONNX export work unchanged with plain rsl_rl.

Usage::

    from rl.configs import make_agent_cfg
    cfg = make_agent_cfg("rpo_full", max_iterations=100, algorithm={"learning_rate": 5e-4})
    runner = OnPolicyRunner(env, cfg, log_dir, device)
"""

from __future__ import annotations

import copy
import dataclasses
import inspect
import math
from dataclasses import dataclass, field
from typing import Any

from uav_warp.config import apply_overrides

ALGOS = ("ppo", "rpo", "rpo_critic", "rpo_lstm", "rpo_full")
"""Valid algorithm names, in ablation order; ``rpo_full`` is the reference method and the default."""

DEFAULT_ALGO = "rpo_full"


@dataclass
class DistributionCfg:
    """Actor output distribution: diagonal Gaussian, state-independent std, tanh-bounded mean."""

    class_name: str = "rl.distributions:BoundedGaussianDistribution"
    """``BoundedGaussianDistribution`` for PPO; RPO configs use ``rl.rpo:RPOGaussianDistribution``."""

    init_std: float = 0.5
    """Initial action std. Actions live in [-1, 1] (rotor thrust 0..T_max); hover is near a = -0.33 for a
    thrust-to-weight of 3. A std of 0.5 (a quarter of the range) explores enough to find hover and descent
    while leaving most early episodes airborne; rsl_rl's 1.0 saturates the action clip about a third of the
    time. With ``entropy_coef = 0`` the std is then shaped by the policy gradient alone."""

    std_type: str = "log"
    """Learn log(std): a gradient step can never push the std through zero (the "scalar" form then relies on
    clamping to 1e-6)."""

    std_range: tuple[float, float] = (1e-3, 2.0)
    """Clamp on the std, in action units: a floor keeps log-probabilities finite late in training; the
    ceiling stops the std from growing past the whole action range."""

    mean_activation: str | None = "tanh"
    """``tanh`` bounds the mean to the action range (the reference method's "Gaussian mean (tanh-bounded)")."""

    init_output_gain: float | None = 0.01
    """Orthogonal gain of the actor head's last layer (Andrychowicz et al. 2021, "What matters in on-policy RL":
    scale the last policy layer down 100x). The initial mean is then ~``init_mean`` on every rotor for every
    observation: equal thrusts, no initial torque imbalance. With PyTorch's default init a random head gives
    each rotor a different command and the airframe flips within ~1 s."""

    init_mean: float = 0.0
    """Initial mean action of every rotor (the head's bias is ``atanh(init_mean)``). 0 = half thrust, 1.5x
    the weight of the default X500 (thrust-to-weight 3). ``tools/train.py`` replaces it with the env's hover
    action ``2 m g / (4 T_max) - 1`` (about -1/3 for the X500) unless ``--agent`` sets it: the first policy
    then hovers instead of climbing away at 0.5 g, and exploration starts around a flyable command."""


@dataclass
class ModelCfg:
    """An rsl_rl ``MLPModel`` or ``RNNModel``."""

    class_name: str = "MLPModel"
    """``MLPModel`` or ``RNNModel`` (rsl_rl.models)."""

    hidden_dims: tuple[int, ...] = (256, 128, 64)
    """MLP hidden layers. Three layers tapering from 256 suit a 13/23-dim input and 4/1-dim output; small
    enough that inference for 4096 envs is negligible next to the simulator."""

    activation: str = "elu"
    """ELU: smooth, non-saturating; rsl_rl's default for control policies."""

    obs_normalization: bool = True
    """Running mean/std normalisation of the model's input (saved in the state dict). The env already applies
    fixed documented scales; normalisation additionally absorbs the unknown spread of privileged critic
    extras (thrusts, contact flags, timers) and of the corrupted policy inputs."""

    distribution_cfg: DistributionCfg | None = None
    """Output distribution (actor only); ``None`` for a deterministic head (critic)."""

    rnn_type: str = "lstm"
    """(RNNModel only) LSTM, as in RPO-LSTM."""

    rnn_hidden_dim: int = 128
    """(RNNModel only) LSTM width. 128 units hold the few seconds of state a 13-dim flickering / noisy
    observation stream needs (position, velocity and their recent history) at a fraction of the cost of
    rsl_rl's default 256 (LSTM cost grows with width squared)."""

    rnn_num_layers: int = 1
    """(RNNModel only) One LSTM layer, as in the reference method."""

    def to_dict(self) -> dict[str, Any]:
        d: dict[str, Any] = {
            "class_name": self.class_name,
            "hidden_dims": list(self.hidden_dims),
            "activation": self.activation,
            "obs_normalization": self.obs_normalization,
        }
        if self.distribution_cfg is not None:
            d["distribution_cfg"] = _as_dict(self.distribution_cfg)
        if self.class_name == "RNNModel":
            d.update(rnn_type=self.rnn_type, rnn_hidden_dim=self.rnn_hidden_dim, rnn_num_layers=self.rnn_num_layers)
        return d


def _recurrent_actor_cfg(distribution: str) -> ModelCfg:
    return ModelCfg(
        class_name="RNNModel",
        hidden_dims=(128, 64),  # head after the LSTM: its 128-dim latent already summarises the history
        distribution_cfg=DistributionCfg(class_name=distribution),
    )


@dataclass
class AlgorithmCfg:
    """PPO / RPO hyper-parameters (keyword arguments of ``rsl_rl.algorithms.PPO`` and :class:`rl.rpo.RPO`)."""

    class_name: str = "rl.rpo:RPO"
    """``rl.algorithm:LandingPPO`` (rsl_rl's PPO with the project's update callbacks and loss terms) or
    ``rl.rpo:RPO``."""

    rpo_alpha: float = 0.5
    """(RPO only) Half-width of the uniform mean shift, in action units; the RPO paper's and the reference
    method's value. Not emitted for PPO (PPO.__init__ takes no extra keys)."""

    num_learning_epochs: int = 5
    """Passes over each rollout. With 4096 envs x 16 steps = 65 536 samples per iteration, 5 epochs of 4
    mini-batches (20 gradient steps) is rsl_rl's tested default for massively parallel on-policy training."""

    num_mini_batches: int = 4
    """Mini-batches per epoch (16 384 samples, or 1024 env trajectories of 16 steps for the LSTM)."""

    clip_param: float = 0.2
    """PPO ratio clip (and value clip); the standard value."""

    gamma: float = 0.99
    """Discount per 10 ms step: an effective horizon of ~1 s. The reward is dense (``r_dist`` grows every
    step the UAV is closer to the deck), so a short horizon suffices to steer towards and onto the deck, and
    it keeps value targets (~ reward / (1 - gamma)) well scaled."""

    lam: float = 0.95
    """GAE lambda; the standard bias/variance trade-off."""

    value_loss_coef: float = 1.0
    """Value loss weight. Actor and critic are separate networks whose gradients are clipped separately, so
    this only scales the critic's step size relative to its learning rate."""

    entropy_coef: float = 0.0
    """No entropy bonus (reference recipe): in RPO the mean perturbation maintains exploration; for PPO it
    keeps the baseline identical except for the perturbation."""

    learning_rate: float = 1.0e-3
    """Initial Adam learning rate; adapted by the KL schedule below."""

    max_grad_norm: float = 1.0
    """Gradient-norm clip (applied to actor and critic separately by rsl_rl)."""

    schedule: str = "adaptive"
    """Adjust the lr by 1.5x to keep the per-mini-batch KL(old || new) near ``desired_kl``. RPO computes this
    KL from the unshifted Gaussian, so the perturbation does not collapse the lr (see :mod:`rl.rpo`)."""

    desired_kl: float = 0.01
    """Target KL for the adaptive schedule (rsl_rl default)."""

    use_clipped_value_loss: bool = True
    """PPO2-style value clipping: damps value-target jumps after resets."""

    normalize_advantage_per_mini_batch: bool = False
    """Normalise advantages once over the whole rollout (more stable with large batches)."""

    use_mixed_precision: bool = False
    """rsl_rl's bf16 autocast of the update's forward pass and losses (a speed option; it changes the arithmetic,
    see docs/benchmarks.md)."""

    optimizer: str = "adam"
    """rsl_rl's optimizer: ``adam`` (default), ``adamw``, ``sgd`` or ``rmsprop``. Emitted only when not ``adam``
    (rsl_rl's own default), so that configs stored before this field existed read the same."""

    def to_dict(self) -> dict[str, Any]:
        d = _as_dict(self)
        if self.class_name != RPO_ALGORITHM:
            d.pop("rpo_alpha")
        if self.optimizer == "adam":
            d.pop("optimizer")
        return d


@dataclass
class AgentCfg:
    """A complete ``OnPolicyRunner`` config (rsl_rl 5.5 schema)."""

    algo: str = DEFAULT_ALGO
    """Name of this configuration (one of :data:`ALGOS`); informational, rsl_rl ignores it."""

    num_steps_per_env: int = 16
    """Rollout length per env per iteration (reference recipe: 16). Also the truncated-BPTT length of the
    LSTM: rsl_rl trains recurrent actors on the padded 16-step trajectories of each rollout."""

    max_iterations: int = 500
    """Training iterations (reference recipe: 500, ~33 M env steps at 4096 envs)."""

    save_interval: int = 50
    """Write an rsl_rl checkpoint every this many iterations (and always at the end)."""

    obs_groups: dict[str, list[str]] = field(default_factory=lambda: {"actor": ["policy"], "critic": ["policy"]})
    """rsl_rl observation set -> env observation groups."""

    actor: ModelCfg = field(default_factory=ModelCfg)
    critic: ModelCfg = field(default_factory=ModelCfg)
    algorithm: AlgorithmCfg = field(default_factory=AlgorithmCfg)

    logger: Any = "tensorboard"
    """``"tensorboard"`` or ``{"class_name": "WandbLogWriter", "project_name": ...}``."""

    check_for_nan: bool = False
    """Let the runner assert finite observations/rewards each step. Off: it costs one host sync per step, and
    the env itself detects a non-finite state, resets only that env and counts it (``nonfinite_resets``)."""

    seed: int = 0
    """Recorded for reproducibility (``tools/train.py`` seeds torch and the env with it)."""

    run_name: str = ""
    """Shown in the console log."""

    torch_compile_mode: str | None = None
    """rsl_rl's ``torch.compile`` of actor and critic: None (off), ``"default"`` or
    ``"max-autotune-no-cudagraphs"`` (rsl_rl rejects the CUDA-graph modes). A speed option; see
    docs/benchmarks.md."""

    fused_optimizer: bool = False
    """Build the algorithm's Adam with ``fused=True`` (one kernel for all parameters instead of one per tensor;
    the same update rule). A speed option (:mod:`rl.speed`)."""

    matmul_tf32: bool = False
    """Let float32 matrix products use TF32 on CUDA (``torch.set_float32_matmul_precision("high")``; a 10-bit
    mantissa in the products, accumulation in float32). cuDNN's LSTM already uses TF32 by torch's default. A
    speed option (:mod:`rl.speed`); it changes the arithmetic."""

    graph_update: bool | None = None
    """Run each policy update on fixed-shape mini-batch steps with the learning rate and the loss sums on the
    device, each step one CUDA-graph replay on a CUDA device (:mod:`rl.graph_update`). The same update as rsl_rl's
    within float tolerance. None (the default): on for a CUDA device where the run allows it (not with mixed
    precision, RND, symmetry or several GPUs), off on the CPU, where the same code runs eagerly and is slower than
    rsl_rl's; true or false forces it (true with an unsupported option is an error naming it). Emitted only when
    set, so that configs stored before it read the same."""

    graph_act: bool | None = None
    """Run the rollout's policy step (actor, critic, sampled action) on static buffers, one CUDA-graph replay per
    env step on a CUDA device (:mod:`rl.graph_act`). The same outputs as rsl_rl's ``act`` within float tolerance.
    None (the default): on for a CUDA device where the models allow it (an LSTM or feed-forward actor, a
    feed-forward critic), off on the CPU; true or false forces it. Emitted only when set."""

    std_ceiling: list[tuple[int, float]] | None = None
    """A ceiling on the actor's action std over the learning iterations, ``[[iteration, max_std], ...]``: none
    before the first point, linear between points, the last std after it (:mod:`rl.std_ceiling`). None (the
    default): the distribution's ``std_range`` only. Emitted only when set."""

    recurrent_batches_once: bool = True
    """Build a recurrent update's mini-batches once per update rather than once per epoch
    (:mod:`rl.recurrent_batches`): the same tensors in the same order as rsl_rl's generator, without its
    per-epoch host syncs and copies. On by default since it does not change what is learned; ``false`` runs rsl_rl's
    own generator."""

    def to_dict(self) -> dict[str, Any]:
        return {
            "algo": self.algo,
            "num_steps_per_env": self.num_steps_per_env,
            "max_iterations": self.max_iterations,
            "save_interval": self.save_interval,
            "obs_groups": copy.deepcopy(self.obs_groups),
            "actor": self.actor.to_dict(),
            "critic": self.critic.to_dict(),
            "algorithm": self.algorithm.to_dict(),
            "logger": copy.deepcopy(self.logger),
            "check_for_nan": self.check_for_nan,
            "seed": self.seed,
            "run_name": self.run_name,
            "torch_compile_mode": self.torch_compile_mode,
            "fused_optimizer": self.fused_optimizer,
            "matmul_tf32": self.matmul_tf32,
            "recurrent_batches_once": self.recurrent_batches_once,
            **({"graph_update": self.graph_update} if self.graph_update is not None else {}),
            **({"graph_act": self.graph_act} if self.graph_act is not None else {}),
            **({"std_ceiling": [list(p) for p in self.std_ceiling]} if self.std_ceiling is not None else {}),
        }


def _as_dict(obj) -> dict[str, Any]:
    d = dataclasses.asdict(obj)
    return {k: list(v) if isinstance(v, tuple) else v for k, v in d.items()}


RPO_ALGORITHM = "rl.rpo:RPO"
PPO_ALGORITHM = "rl.algorithm:LandingPPO"
RPO_DIST = "rl.rpo:RPOGaussianDistribution"
PPO_DIST = "rl.distributions:BoundedGaussianDistribution"

PPO_STD_RANGE = (0.3, 2.0)
"""Action-std clamp ``(min, max)`` of the ``ppo`` config. ``ppo`` has no entropy bonus (``entropy_coef = 0``), so
without a floor its std collapses during training and the deterministic policy stops exploring the touchdown; the
floor keeps it at >= 0.3. The RPO configs keep the shared 1e-3 floor: RPO's mean shift holds the std well above
it."""


def agent_cfg(algo: str = DEFAULT_ALGO) -> AgentCfg:
    """The :class:`AgentCfg` dataclass of ``algo`` (see the module table)."""
    if algo not in ALGOS:
        raise ValueError(f"unknown algo {algo!r}; valid algos: {', '.join(ALGOS)}")
    mlp_actor = ModelCfg(distribution_cfg=DistributionCfg(class_name=RPO_DIST))
    symmetric = {"actor": ["policy"], "critic": ["policy"]}
    asymmetric = {"actor": ["policy"], "critic": ["critic"]}
    if algo == "ppo":
        return AgentCfg(
            algo=algo,
            obs_groups=symmetric,
            actor=ModelCfg(distribution_cfg=DistributionCfg(class_name=PPO_DIST, std_range=PPO_STD_RANGE)),
            algorithm=AlgorithmCfg(class_name=PPO_ALGORITHM),
        )
    if algo == "rpo":
        return AgentCfg(algo=algo, obs_groups=symmetric, actor=mlp_actor)
    if algo == "rpo_critic":
        return AgentCfg(algo=algo, obs_groups=asymmetric, actor=mlp_actor)
    if algo == "rpo_lstm":
        return AgentCfg(algo=algo, obs_groups=symmetric, actor=_recurrent_actor_cfg(RPO_DIST))
    return AgentCfg(algo=algo, obs_groups=asymmetric, actor=_recurrent_actor_cfg(RPO_DIST))  # rpo_full


def make_agent_cfg(algo: str = DEFAULT_ALGO, **overrides: Any) -> dict[str, Any]:
    """rsl_rl runner config dict for ``algo`` with optional overrides.

    Overrides are :class:`AgentCfg` fields (``max_iterations=100``, ``num_steps_per_env=8``, ``seed=1``,
    ``logger={...}``); nested configs take a dict of their own fields, merged onto the defaults, e.g.
    ``algorithm={"rpo_alpha": 0.3}``, ``actor={"hidden_dims": [64, 64]}``,
    ``actor={"distribution_cfg": {"init_std": 1.0}}``. ``obs_groups`` is replaced, not merged. They resolve through
    :func:`uav_warp.config.apply_overrides`, the engine of every configuration: an unknown algo, key or a value of the
    wrong type raises ``ValueError`` naming the dotted key.
    """
    cfg = apply_overrides(agent_cfg(algo), overrides)
    for name in ("actor", "critic"):
        model = getattr(cfg, name)
        given = sorted(k for k in overrides.get(name, {}) if k.startswith("rnn_"))
        if given and model.class_name != "RNNModel":
            raise ValueError(f"{name}.{given[0]}: only an RNNModel {name} has it ({name}.class_name is "
                             f"{model.class_name!r})")
    if "rpo_alpha" in overrides.get("algorithm", {}) and cfg.algorithm.class_name != RPO_ALGORITHM:
        raise ValueError(f"algorithm.rpo_alpha: only RPO has it (algorithm.class_name is "
                         f"{cfg.algorithm.class_name!r})")
    if cfg.torch_compile_mode not in COMPILE_MODES:
        raise ValueError(f"torch_compile_mode: expected one of {COMPILE_MODES}, got {cfg.torch_compile_mode!r}")
    if cfg.algorithm.optimizer not in OPTIMIZERS:
        raise ValueError(f"algorithm.optimizer: expected one of {', '.join(OPTIMIZERS)}, "
                         f"got {cfg.algorithm.optimizer!r}")
    check_std_ceiling(cfg.std_ceiling)
    out = cfg.to_dict()
    check_class_kwargs(out)
    return out


STD_CEILING_OPTION = "std_ceiling"
"""The option :func:`check_std_ceiling` names (:mod:`rl.std_ceiling`)."""


def check_std_ceiling(points) -> None:
    """``ValueError`` naming :data:`STD_CEILING_OPTION` unless ``points`` (``AgentCfg.std_ceiling``) is None or a
    non-empty list of ``[iteration, max_std]`` with int iterations >= 0 strictly increasing and finite stds > 0."""
    if points is None:
        return
    if len(points) == 0:
        raise ValueError(f"{STD_CEILING_OPTION}: expected [[iteration, max_std], ...] with at least one point (or "
                         "null), got []")
    last = -1
    for p in points:
        if len(p) != 2:
            raise ValueError(f"{STD_CEILING_OPTION}: each point is [iteration, max_std], got {list(p)!r}")
        it, std = p
        if isinstance(it, bool) or not isinstance(it, int) or it < 0:
            raise ValueError(f"{STD_CEILING_OPTION}: iterations must be ints >= 0, got {it!r}")
        if it <= last:
            raise ValueError(f"{STD_CEILING_OPTION}: iterations must be strictly increasing, got "
                             f"{[q[0] for q in points]}")
        if isinstance(std, bool) or not isinstance(std, (int, float)) or not math.isfinite(std) or std <= 0.0:
            raise ValueError(f"{STD_CEILING_OPTION}: max_std must be a finite number > 0, got {std!r}")
        last = it


OPTIMIZERS = ("adam", "adamw", "sgd", "rmsprop")
"""``algorithm.optimizer`` values rsl_rl's PPO builds."""

COMPILE_MODES = (None, "default", "max-autotune-no-cudagraphs")
"""``torch_compile_mode`` values rsl_rl accepts (its CUDA-graph modes are rejected by rsl_rl itself)."""


_RESERVED = {"algorithm": {"actor", "critic", "storage", "device", "multi_gpu_cfg"},
             "model": {"obs", "obs_groups", "obs_set", "output_dim"}, "distribution": {"output_dim"}}


def _check_kwargs(section: str, class_cfg: dict[str, Any], reserved: set[str], extra: set[str] = frozenset()) -> None:
    from rsl_rl.utils import resolve_callable

    cls = resolve_callable(class_cfg["class_name"])
    params = inspect.signature(cls.__init__).parameters
    if any(p.kind is inspect.Parameter.VAR_KEYWORD for p in params.values()) and cls.__init__ is not object.__init__:
        # Subclasses forwarding **kwargs (RPO, RPOGaussianDistribution): also accept the parent's arguments.
        names = set()
        for base in cls.__mro__:
            if "__init__" in vars(base):
                names |= set(inspect.signature(base.__init__).parameters)
    else:
        names = set(params)
    valid = names - reserved - {"self", "args", "kwargs"}
    unknown = sorted(set(class_cfg) - {"class_name"} - valid - set(extra))
    if unknown:
        raise ValueError(f"unknown {section} keys {unknown} for {class_cfg['class_name']}; valid: {sorted(valid)}")


def check_class_kwargs(cfg: dict[str, Any]) -> None:
    """Reject keys that the algorithm / model / distribution constructors do not take (typos fail early)."""
    _check_kwargs("algorithm", cfg["algorithm"], _RESERVED["algorithm"], {"share_cnn_encoders"})
    for name in ("actor", "critic"):
        _check_kwargs(name, cfg[name], _RESERVED["model"])
        if cfg[name].get("distribution_cfg"):
            _check_kwargs(f"{name}.distribution_cfg", cfg[name]["distribution_cfg"], _RESERVED["distribution"])
