"""Soak test of the landing env under hostile actions and injected faults (what ``uav-warp-soak`` runs).

For each scenario, two envs of the same seed step in lockstep for ``steps`` control steps: the *faulty* one gets
the adversarial actions with NaN / inf bursts in a fraction of its envs, the *clean* twin the same actions with
the bursts replaced by the hover command. Action patterns, by env index modulo 4: saturated bang-bang
(+-1 switching every 25 steps), uniform random in [-1.5, 1.5] (out of range: clipped), a sign flip every step,
and hover plus noise. After every step it checks that

- no non-finite value leaves the faulty env in observations, rewards, dones or ``extras["log"]``;
- every injected fault is counted (``nonfinite_actions``) and ends that env's episode (lost = injected - counted);
- the envs that never received a fault are bit-identical in both envs (observations, rewards, dones);

and that the resident memory does not grow while stepping (``step_growth_mib``). Calls with actions of the wrong
dtype, shape or type are made too and must raise without changing the env.

With a ``time_limit_s``, each scenario gets an equal share of the time still left when it starts and stops after
``steps`` or at the end of its share, whichever comes first, so that every family is soaked within the limit
(building a scenario's two envs counts against its share; once the limit is spent, the scenarios left are skipped);
the report gives the steps each scenario ran (``steps_run``) and all counts refer to those steps.

Both envs sort their contacts (``SimCfg.deterministic_contacts``): the solver sums each body's contact corrections
in contact-buffer order, and unsorted that order depends on how many of the *other* envs' shape pairs overlap, so a
faulty env's reset could change a healthy env's trajectory in the last bits (measured: 1 step in 2 M at 4096 envs
with dynamics randomisation). On CUDA the solver's atomics sum those corrections in scheduling order as well, so
both envs also compile the solver in Warp's deterministic mode (``SimCfg.deterministic_solver``). The bit-identity
check is a check of isolation, so it runs with both.

With ``check_isolation=False`` each scenario steps the faulty env alone, with the simulator's default settings
(no contact sort, no deterministic solver, the configuration that trains and evaluates): every other check runs,
``healthy_mismatches`` is None, and on CUDA it runs many times faster (the deterministic solver is slow at scale).
"""

from __future__ import annotations

import math
import os
import time
from dataclasses import asdict, dataclass, field

import torch

from uav_warp.world import SimCfg

from .names import SOAK_SCENARIOS
from .scenarios import make_env

DEFAULT_SCENARIOS = SOAK_SCENARIOS
"""The scenarios :func:`soak` runs by default (:data:`tasks.names.SOAK_SCENARIOS`)."""


@dataclass
class SoakReport:
    """Figures of one soak run (counts are env steps or faults, summed over scenarios)."""

    num_envs: int
    steps_per_scenario: int
    scenarios: list[str]
    device: str
    env_steps: int = 0
    """Env steps of the faulty env (the clean twin runs as many again)."""
    faults_injected: int = 0
    faults_counted: int = 0
    faults_lost: int = 0
    """Injected faults the counter missed (injected - counted)."""
    faults_not_reset: int = 0
    """Injected faults after which that env's episode did not end at once."""
    leaked_nonfinite: int = 0
    """Non-finite values that left the faulty env (observations, rewards, log entries)."""
    healthy_mismatches: int | None = 0
    """Steps at which an env that never received a fault differed from its clean twin (None: not checked)."""
    bad_calls_rejected: int = 0
    time_limit_s: float | None = None
    """The wall-time limit of the run [s], or None (every scenario runs ``steps_per_scenario`` steps)."""
    steps_run: list[int] = field(default_factory=list)
    """Control steps each scenario ran (fewer than ``steps_per_scenario`` where its time share ended first)."""
    rss_mib: list[float] = field(default_factory=list)
    """Resident memory after each scenario [MiB] (each scenario builds two new envs, one without the isolation
    check)."""
    step_growth_mib: list[float] = field(default_factory=list)
    """Per scenario, resident memory at its last step minus at 10 % of its steps [MiB]: growth while stepping."""
    wall_s: float = 0.0

    @property
    def memory_growth_mib(self) -> float:
        """The largest growth of resident memory while stepping one pair of envs [MiB]."""
        return max(self.step_growth_mib, default=0.0)

    @property
    def ok(self) -> bool:
        return (self.faults_lost == 0 and self.faults_not_reset == 0 and self.leaked_nonfinite == 0
                and not self.healthy_mismatches)

    def to_dict(self) -> dict:
        return {**asdict(self), "memory_growth_mib": self.memory_growth_mib, "ok": self.ok}


def rss_mib() -> float:
    """Resident set size of this process [MiB] (Linux ``/proc``; 0 elsewhere)."""
    try:
        with open("/proc/self/statm") as f:
            return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2**20
    except (OSError, ValueError):
        return 0.0


def adversarial_actions(k: int, n: int, gen: torch.Generator, hover: float, device) -> torch.Tensor:
    """Step ``k``'s actions (n, 4) of the four patterns (see the module docstring)."""
    idx = torch.arange(n, device=device)
    bang = torch.where(torch.tensor((k // 25) % 2 == 0, device=device), 1.0, -1.0).expand(n, 4)
    rand = torch.rand(n, 4, generator=gen, device=device) * 3.0 - 1.5
    flip = torch.full((n, 4), 1.0 if k % 2 == 0 else -1.0, device=device)
    calm = hover + 0.05 * torch.randn(n, 4, generator=gen, device=device)
    pattern = (idx % 4)[:, None]
    return torch.where(pattern == 0, bang, torch.where(pattern == 1, rand, torch.where(pattern == 2, flip, calm)))


def _nonfinite(obs, rew, extras) -> int:
    bad = sum(int((~torch.isfinite(obs[g])).sum()) for g in obs.keys()) + int((~torch.isfinite(rew)).sum())
    return bad + sum(0 if math.isfinite(float(v)) else 1 for v in extras["log"].values())


def _bad_calls(env) -> int:
    """Wrong inputs that must raise; returns how many did."""
    n = env.num_envs
    rejected = 0
    for bad in (torch.zeros(n, 4, dtype=torch.float64, device=env.device), torch.zeros(n + 1, 4, device=env.device),
                torch.zeros(n, 3, device=env.device), [[0.0] * 4] * n):
        try:
            env.step(bad)
        except (TypeError, ValueError):
            rejected += 1
    return rejected


def soak(num_envs: int = 256, steps: int = 800, scenarios=DEFAULT_SCENARIOS, device: str = "cpu",
         fault_fraction: float = 0.05, fault_rate: float = 0.02, seed: int = 0, log=print,
         time_limit_s: float | None = None, check_isolation: bool = True) -> SoakReport:
    """Run the soak (module docstring); ``fault_fraction`` of the envs receive NaN / inf bursts, each of them on
    ``fault_rate`` of the steps; ``time_limit_s`` [s] bounds the wall time; ``check_isolation=False`` runs without
    the clean twin (module docstring)."""
    if not (0.0 <= fault_fraction <= 1.0 and 0.0 <= fault_rate <= 1.0):
        raise ValueError("fault_fraction and fault_rate must be in [0, 1]")
    if time_limit_s is not None and not time_limit_s > 0:
        raise ValueError(f"time_limit_s must be > 0 seconds or None (got {time_limit_s})")
    rep = SoakReport(num_envs, steps, list(scenarios), str(device), time_limit_s=time_limit_s,
                     healthy_mismatches=0 if check_isolation else None)
    sim = SimCfg(deterministic_contacts=True, deterministic_solver=True) if check_isolation else SimCfg()
    t0 = time.perf_counter()
    dev = torch.device(device)
    faulty_envs = torch.zeros(num_envs, dtype=torch.bool, device=dev)
    faulty_envs[: max(1, int(round(fault_fraction * num_envs)))] = fault_fraction > 0
    faulty_envs = faulty_envs[torch.randperm(num_envs, generator=torch.Generator().manual_seed(seed)).to(dev)]
    for i, scenario in enumerate(scenarios):
        deadline = math.inf
        if time_limit_s is not None:
            now = time.perf_counter()
            left = t0 + time_limit_s - now
            if left <= 0:  # the limit is spent: the scenarios left are not built
                rep.steps_run.append(0)
                log(f"[soak] {scenario}: skipped, the time limit is spent")
                continue
            deadline = now + left / (len(scenarios) - i)
        faulty, clean = (make_env(scenario, num_envs=num_envs, device=device, seed=seed, episode_length_s=4.0,
                                  sim=sim) if check_isolation or j == 0 else None for j in range(2))
        hover = faulty.cfg.quadrotor.hover_action
        gen = torch.Generator(device=dev).manual_seed(seed)
        touched = torch.zeros(num_envs, dtype=torch.bool, device=dev)
        injected_here = 0
        rep.bad_calls_rejected += _bad_calls(faulty)
        rss_start = rss_mib()
        ran = 0
        for k in range(steps):
            if time.perf_counter() > deadline:
                break
            ran = k + 1
            if k == steps // 10:
                rss_start = rss_mib()
            a = adversarial_actions(k, num_envs, gen, hover, dev)
            burst = faulty_envs & (torch.rand(num_envs, generator=gen, device=dev) < fault_rate)
            value = torch.where(torch.rand(num_envs, 1, generator=gen, device=dev) < 0.5, math.nan, math.inf)
            a_faulty = torch.where(burst[:, None], value.expand(num_envs, 4), a)
            a_clean = torch.where(burst[:, None], torch.full_like(a, hover), a)
            touched |= burst
            injected_here += int(burst.sum())
            obs_f, rew_f, done_f, ext_f = faulty.step(a_faulty)
            rep.leaked_nonfinite += _nonfinite(obs_f, rew_f, ext_f)
            rep.faults_not_reset += int((burst & ~done_f).sum())  # a fault must end that episode now
            if clean is None:
                continue
            obs_c, rew_c, done_c, _ = clean.step(a_clean)
            h = ~touched
            same = all(torch.equal(x[h], y[h]) for x, y in ((obs_f["policy"], obs_c["policy"]),
                                                             (obs_f["critic"], obs_c["critic"]), (rew_f, rew_c),
                                                             (done_f, done_c)))
            rep.healthy_mismatches += 0 if same else 1
        rep.step_growth_mib.append(rss_mib() - rss_start)
        counted = int(float(ext_f["log"]["nonfinite_actions"])) if ran else 0  # no step: its share went on the build
        rep.faults_injected += injected_here
        rep.faults_counted += counted
        rep.faults_lost += max(0, injected_here - counted)
        rep.env_steps += ran * num_envs
        rep.steps_run.append(ran)
        del faulty, clean
        rep.rss_mib.append(rss_mib())
        log(f"[soak] {scenario}: {ran} steps, {ran * num_envs} env steps, faults injected {injected_here}, "
            f"counted {counted}; leaked {rep.leaked_nonfinite}, healthy mismatches "
            f"{'not checked' if rep.healthy_mismatches is None else rep.healthy_mismatches}, "
            f"rss {rep.rss_mib[-1]:.0f} MiB")
    rep.wall_s = time.perf_counter() - t0
    return rep


__all__ = ["DEFAULT_SCENARIOS", "SoakReport", "adversarial_actions", "rss_mib", "soak"]
