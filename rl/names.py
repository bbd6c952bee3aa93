"""Names the learning side's programs offer, as plain tables importable without torch (``--help`` lists them).

The objects behind them live in heavier modules: :data:`rl.evaluate.CONTROLLERS` maps each controller name to its
factory, :func:`rl.selection.pick` counts each metric.
"""

CONTROLLER_NAMES = ("policy", "lee_ekf", "lee_ekf:naive", "lee_ekf:gated", "lee_ekf:privileged", "lee_ekf:adaptive",
                    "lee_ekf:privileged_adaptive", "lee_ekf:adaptive_delay")
"""Controllers ``uav-warp-play --controller`` flies: a trained ``policy``, or the Lee-EKF baseline (``lee_ekf`` is
``lee_ekf:naive``; ``lee_ekf:privileged`` flies on the clean, undelayed state: a teacher or an upper bound;
``:adaptive`` adds a disturbance observer for wind and airframe errors to ``gated``, ``:privileged_adaptive`` to
``privileged``; ``:adaptive_delay`` is ``:adaptive`` told the true observation delay, a teacher); the keys of
:data:`rl.evaluate.CONTROLLERS`, in order."""

METRICS = ("successes", "safe_landings")
"""Counts a checkpoint can be picked by (keys of a scenario's metrics in :func:`rl.evaluate.evaluate`)."""

__all__ = ["CONTROLLER_NAMES", "METRICS"]
