"""A headless animation of the first trials of an evaluation (``uav-warp-play --video landings.gif``).

One column per trial: above, the top-down view (world x-y) with the deck as the Husky's top plate, turning with the
vehicle; below, the side view along the UAV's offset from the deck (horizontal distance from the deck centre
against height above the ground). The UAV is drawn as its two rotor arms, rotated by its full attitude and
projected onto each view (a tilt shortens the arms), with the path it flew so far; the title of each column shows
the trial's time and, once it ended, its outcome. Written with matplotlib (GIF through Pillow, MP4 through ffmpeg
when it is installed).
"""

from __future__ import annotations

import numpy as np

from .plots import plt


def _rotate(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Vectors ``v`` (..., 3) rotated by unit quaternions ``q`` (..., 4) in (x, y, z, w) order."""
    u, w = q[..., :3], q[..., 3:4]
    t = 2.0 * np.cross(u, v)
    return v + w * t + np.cross(u, t)


def render_landings(path: str, uav: np.ndarray, deck: np.ndarray, alive: np.ndarray, outcomes: list[str],
                    arm_points: np.ndarray, deck_size: tuple[float, float], deck_height: float, dt: float,
                    fps: float = 10.0, title: str = "") -> str:
    """Write the animation to ``path`` (``.gif`` or ``.mp4``); returns ``path``.

    ``uav`` (T, K, 7) and ``deck`` (T, K, 7): position [m] and quaternion (x, y, z, w) per step, world frame;
    ``alive`` (T, K): the steps of each trial (a trial's last pose is held after it ends); ``arm_points`` (4, 3):
    rotor hub positions in the body frame [m]; ``dt``: the step [s]; ``fps``: frames per second of the animation
    (one frame every ``1 / (fps dt)`` steps, played in real time).
    """
    from matplotlib import animation
    from matplotlib.patches import Polygon

    steps, k = uav.shape[:2]
    last = np.array([np.flatnonzero(alive[:, i]).max() if alive[:, i].any() else 0 for i in range(k)])
    stride = max(1, round(1.0 / (fps * dt)))
    frames = list(range(0, int(last.max()) + 1, stride)) + [int(last.max())]
    fig, axes = plt.subplots(2, k, figsize=(3.2 * k, 5.6), squeeze=False)
    half = np.array(deck_size) / 2.0
    corners = np.array([[half[0], half[1], 0], [-half[0], half[1], 0], [-half[0], -half[1], 0],
                        [half[0], -half[1], 0]])
    artists = []
    for i in range(k):
        top, side = axes[0, i], axes[1, i]
        life = slice(0, last[i] + 1)
        rel = uav[life, i, :2] - deck[life, i, :2]
        both = np.concatenate([uav[life, i, :2], deck[life, i, :2]])
        lo, hi = both.min(axis=0), both.max(axis=0)
        centre, span = (lo + hi) / 2.0, max(1.0, float((hi - lo).max()) / 2.0 + 0.6)
        top.set_xlim(centre[0] - span, centre[0] + span)
        top.set_ylim(centre[1] - span, centre[1] + span)
        top.set_aspect("equal")
        top.set_xlabel("x [m]")
        top.set_ylabel("y [m]") if i == 0 else None
        reach = max(1.0, float(np.linalg.norm(rel, axis=1).max()) + 0.3)
        side.set_xlim(-0.3, reach)
        side.set_ylim(0.0, max(1.0, float(uav[life, i, 2].max()) + 0.3))
        side.set_aspect("equal")
        side.set_xlabel("distance from deck centre [m]")
        side.set_ylabel("height [m]") if i == 0 else None
        side.axhline(0.0, color="0.4", lw=1)
        plate = Polygon(np.zeros((4, 2)), closed=True, fc="0.75", ec="0.3")
        top.add_patch(plate)
        trail_top, = top.plot([], [], color="tab:blue", lw=1)
        trail_side, = side.plot([], [], color="tab:blue", lw=1)
        deck_side, = side.plot([-half[0], half[0]], [deck_height, deck_height], color="0.3", lw=4)
        arms_top = [top.plot([], [], color="tab:red", lw=2)[0] for _ in range(2)]
        arms_side = [side.plot([], [], color="tab:red", lw=2)[0] for _ in range(2)]
        artists.append((top, plate, trail_top, trail_side, deck_side, arms_top, arms_side))
    fig.suptitle(title)
    fig.tight_layout()

    def draw(t: int):
        for i, (top, plate, trail_top, trail_side, deck_side, arms_top, arms_side) in enumerate(artists):
            s = min(t, int(last[i]))
            p, q = uav[s, i, :3], uav[s, i, 3:7]
            dp, dq = deck[s, i, :3], deck[s, i, 3:7]
            plate.set_xy((_rotate(dq, corners) + dp)[:, :2])
            trail_top.set_data(uav[: s + 1, i, 0], uav[: s + 1, i, 1])
            # side view: the horizontal distance from the deck centre; the arms seen along the current offset
            off = uav[: s + 1, i, :2] - deck[: s + 1, i, :2]
            dist = np.linalg.norm(off, axis=1)
            axis = off[-1] / dist[-1] if dist[-1] > 1e-3 else np.array([1.0, 0.0])
            trail_side.set_data(dist, uav[: s + 1, i, 2])
            hubs = _rotate(np.broadcast_to(q, (4, 4)), arm_points) + p
            for a, (m, n) in enumerate(((0, 2), (1, 3))):  # rotors 1-3 and 2-4: the two arms of the X
                arms_top[a].set_data(hubs[[m, n], 0], hubs[[m, n], 1])
                arms_side[a].set_data(dist[-1] + (hubs[[m, n], :2] - p[:2]) @ axis, hubs[[m, n], 2])
            done = f", {outcomes[i]}" if t >= last[i] else ""
            top.set_title(f"trial {i}: {s * dt:4.1f} s{done}", fontsize=9)
        return []

    anim = animation.FuncAnimation(fig, draw, frames=frames, blit=False)
    writer = animation.PillowWriter(fps=fps) if path.endswith(".gif") else animation.FFMpegWriter(fps=fps)
    anim.save(path, writer=writer)
    plt.close(fig)
    return path


__all__ = ["render_landings"]
