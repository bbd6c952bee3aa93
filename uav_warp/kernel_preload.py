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

import os
import sys
from collections.abc import Iterable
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


def named_modules(names: Iterable[str]) -> list[tuple[wp.Module, int | None]]:
    """The Warp modules of the imported Python modules ``names``, at the default block size (a name not imported
    yet is skipped: nothing of it can be launched)."""
    return [(wp.get_module(n), None) for n in names if n in sys.modules]


def preload(device, modules: Iterable[wp.Module | tuple[wp.Module, int | None]], warmups: Iterable = (),
            max_workers: int | None = None) -> None:
    """Compile (or read from the kernel cache) and load ``modules`` on ``device``, and run ``warmups``
    (callables), ``max_workers`` jobs at a time (default: ``min(MAX_WORKERS, os.cpu_count())``). An entry of
    ``modules`` is a module (the default block size) or a ``(module, block_dim)`` pair. A warm-up launches the
    generic kernels that no list can name: their overloads exist only once a launch gave them argument types."""
    jobs = {}
    for entry in modules:
        module, block_dim = entry if isinstance(entry, tuple) else (entry, None)
        jobs[(module.name, block_dim)] = (module, block_dim)
    tasks = [*({"load": job} for job in jobs.values()), *({"call": f} for f in warmups)]
    if not tasks:
        return
    workers = max_workers if max_workers is not None else min(MAX_WORKERS, os.cpu_count() or 1)

    def run(task) -> None:
        if "call" in task:
            task["call"]()
            return
        module, block_dim = task["load"]
        wp.load_module(module, device=device, block_dim=block_dim, max_workers=0)

    if workers <= 1:
        for task in tasks:
            run(task)
        return
    with ThreadPoolExecutor(max_workers=workers) as pool:  # warm-ups first: they hold the longest chains
        for future in [pool.submit(run, t) for t in [*tasks[len(jobs):], *tasks[:len(jobs)]]]:
            future.result()


__all__ = ["MAX_WORKERS", "NEWTON_MODULES", "named_modules", "preload"]
