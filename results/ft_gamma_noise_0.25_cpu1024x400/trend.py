"""Training trend of tensorboard runs: mean per 50 iterations (Loss/*: median), from the first logged iteration on.

    python results/ft_gamma_noise_0.25_cpu1024x400/trend.py <log_dir> [<log_dir> ...]
"""

import glob
import sys

import numpy as np
from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

TAGS = ("Episode/success_rate", "Episode/crash_rate", "Episode/touchdown_speed", "Episode/stayed_on_deck_rate",
        "Loss/learning_rate", "Loss/value")

for log_dir in sys.argv[1:]:
    ea = EventAccumulator(glob.glob(f"{log_dir}/events.out.tfevents*")[0], size_guidance={"scalars": 0})
    ea.Reload()
    print(log_dir)
    for tag in TAGS:
        steps = np.array([e.step for e in ea.Scalars(tag)])
        vals = np.array([e.value for e in ea.Scalars(tag)])
        agg = np.median if tag.startswith("Loss") else np.mean
        cells = [agg(vals[(steps >= a) & (steps < a + 50)]) for a in range(int(steps.min()) // 50 * 50, int(steps.max()) + 1, 50)]
        print("  ", tag.ljust(30), " ".join(f"{c:.3g}" for c in cells))
