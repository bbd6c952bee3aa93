"""Compile and load a scene's Warp modules in parallel, before its first step.

Warp compiles a module the first time one of its kernels is launched, so a fresh machine compiles the modules of
an env's step one after another (on a CUDA device Newton's GJK/MPR narrow phase alone takes about half a minute).
:func:`preload` loads the whole list in several worker threads instead: a cold start then
costs about as long as the largest module, not the sum. A module already in the kernel cache loads in
milliseconds either way.

The list is the modules the step launches: the simulator's own (named by the caller) and Newton's solver and
collision modules (:data:`NEWTON_MODULES`). The narrow-phase kernels Newton generates for the scene's shape pairs
are generic (typed at their first launch), so a warm-up call (one collision pass) compiles them, in a thread beside
the others. ``tests/test_kernel_preload.py`` checks that a reset and steps of an env
with every feature on load nothing outside it.
"""

from __future__ import annotations

import functools
import os
import sys
from collections.abc import Callable, Iterable
from concurrent.futures import ThreadPoolExecutor

import warp as wp

NEWTON_MODULES = {
    "common": ("newton._src.solvers.solver", "newton._src.sim.collide", "newton._src.geometry.narrow_phase",
               "newton._src.geometry.broad_phase_nxn"),
    "xpbd": ("newton._src.solvers.xpbd.kernels",),
    "mujoco": (),
}
"""Newton's Python modules whose kernels a step launches, per solver (``SimCfg.solver``) and for every solver."""

MAX_WORKERS = 16
"""At most this many compile threads (and at most the machine's CPU count)."""


def named_modules(names: Iterable[str]) -> list[wp.Module]:
    """The Warp modules of the imported Python modules ``names`` (a name not imported yet is skipped: nothing of it
    can be launched)."""
    return [wp.get_module(n) for n in names if n in sys.modules]


def preload(device, modules: Iterable[wp.Module], warmups: Iterable[Callable[[], None]] = (),
            max_workers: int | None = None) -> None:
    """Compile (or read from the kernel cache) and load ``modules`` on ``device``, and run ``warmups``,
    ``max_workers`` jobs at a time (default: ``min(MAX_WORKERS, os.cpu_count())``). A warm-up launches the generic
    kernels that no list can name: their overloads exist only once a launch gave them argument types."""
    unique = {m.name: m for m in modules}.values()
    loads = [functools.partial(wp.load_module, m, device=device, max_workers=0) for m in unique]
    jobs = [*warmups, *loads]  # warm-ups first: they hold the longest chains
    workers = max_workers if max_workers is not None else min(MAX_WORKERS, os.cpu_count() or 1)
    if workers <= 1:
        for job in jobs:
            job()
        return
    with ThreadPoolExecutor(max_workers=workers) as pool:
        for future in [pool.submit(job) for job in jobs]:
            future.result()


__all__ = ["MAX_WORKERS", "NEWTON_MODULES", "named_modules", "preload"]
