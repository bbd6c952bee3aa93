"""Matplotlib figures of evaluations and training runs (headless, Agg backend)."""

from __future__ import annotations

import os

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402


def save_figure(fig, path: str) -> str:
    """Lay out, write (creating the folder) and close a figure; returns ``path``."""
    fig.tight_layout()
    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def plot_landing_paths(path: str, uav: np.ndarray, deck: np.ndarray, alive: np.ndarray, touchdown: list,
                       outcomes: list[str], title: str) -> str:
    """3D and top-down plot of UAV and deck paths for a few trials.

    ``uav`` (T, K, 3) and ``deck`` (T, K, 2) positions [m] (world, env frame); ``alive`` (T, K) marks the
    steps of each trial's episode; ``touchdown[k]`` is the (x, y, z) of the first deck contact or None.
    """
    colors = plt.cm.tab10(np.arange(uav.shape[1]) % 10)
    fig = plt.figure(figsize=(12, 5.5))
    ax3 = fig.add_subplot(1, 2, 1, projection="3d")
    ax2 = fig.add_subplot(1, 2, 2)
    for k in range(uav.shape[1]):
        m = alive[:, k]
        u, d = uav[m, k], deck[m, k]
        lbl = f"trial {k}: {outcomes[k]}"
        ax3.plot(u[:, 0], u[:, 1], u[:, 2], color=colors[k], lw=1.5, label=lbl)
        ax3.plot(d[:, 0], d[:, 1], np.zeros(len(d)), color=colors[k], lw=1.0, ls="--")
        ax2.plot(u[:, 0], u[:, 1], color=colors[k], lw=1.5, label=lbl)
        ax2.plot(d[:, 0], d[:, 1], color=colors[k], lw=1.0, ls="--")
        ax2.plot(u[:1, 0], u[:1, 1], "o", color=colors[k], ms=4)
        if touchdown[k] is not None:
            x, y, z = touchdown[k]
            ax3.scatter([x], [y], [z], color=colors[k], marker="x", s=60)
            ax2.plot([x], [y], "x", color=colors[k], ms=9, mew=2)
    ax3.set_xlabel("x [m]")
    ax3.set_ylabel("y [m]")
    ax3.set_zlabel("z [m]")
    ax3.set_title("UAV (solid) and deck (dashed) paths; x = touchdown")
    ax2.set_aspect("equal", adjustable="datalim")
    ax2.set_xlabel("x [m]")
    ax2.set_ylabel("y [m]")
    ax2.set_title("top-down (o = start)")
    ax2.legend(fontsize=7, loc="best")
    fig.suptitle(title)
    return save_figure(fig, path)


def plot_success_bars(path: str, names: list[str], rates: list[float], ci: list[tuple[float, float]],
                      title: str) -> str:
    """Bar chart of success rates per scenario with 95 % intervals."""
    fig, ax = plt.subplots(figsize=(max(5.0, 0.9 * len(names) + 2), 4.2))
    x = np.arange(len(names))
    r = np.asarray(rates, dtype=float)
    lo = r - np.asarray([c[0] for c in ci])
    hi = np.asarray([c[1] for c in ci]) - r
    ax.bar(x, 100 * r, yerr=100 * np.stack([lo, hi]), capsize=3, color="#3a7dce")
    for i, v in enumerate(r):
        ax.text(i, 100 * v + 1.5, f"{100 * v:.0f}", ha="center", fontsize=8)
    ax.set_xticks(x, names, rotation=30, ha="right")
    ax.set_ylim(0, 110)
    ax.set_ylabel("successful landings [%]")
    ax.set_title(title)
    return save_figure(fig, path)
