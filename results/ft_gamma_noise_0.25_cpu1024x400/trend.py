"""Training trend of tensorboard runs: mean per 50 iterations (Loss/*: median), from the first logged iteration on.

    python results/ft_gamma_noise_0.25_cpu1024x400/trend.py <log_dir> [<log_dir> ...]
"""

import glob
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))
from tools.tables import read_scalars  # noqa: E402

TAGS = ("Episode/success_rate", "Episode/crash_rate", "Episode/touchdown_speed", "Episode/stayed_on_deck_rate",
        "Loss/learning_rate", "Loss/value")

for log_dir in sys.argv[1:]:
    scalars = read_scalars(glob.glob(f"{log_dir}/events.out.tfevents*")[0], TAGS)
    print(log_dir)
    for tag in TAGS:
        steps, vals = (np.array(x) for x in scalars[tag])
        agg = np.median if tag.startswith("Loss") else np.mean
        starts = range(int(steps.min()) // 50 * 50, int(steps.max()) + 1, 50)
        cells = [agg(vals[(steps >= a) & (steps < a + 50)]) for a in starts]
        print("  ", tag.ljust(30), " ".join(f"{c:.3g}" for c in cells))
