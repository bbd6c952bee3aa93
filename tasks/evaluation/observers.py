"""Observers of the first trials of an evaluation: an animated USD stage, landing-path plots and an animation."""

from __future__ import annotations

import numpy as np
import torch


def _outcome(records: dict[str, torch.Tensor], k: int) -> str:
    for key, name in (("landed", "landed"), ("crashed", "crashed"), ("out_of_range", "out_of_range")):
        if float(records[key][k].nan_to_num(0.0)) > 0.5:
            return name
    return "none"


class _FirstTrials:
    """Host copies of the first K trials' UAV pose, platform pose (position + quaternion xyzw, world frame), rotor
    thrust and deck contact per step."""

    def __init__(self, k: int):
        self.k = k
        self.uav, self.husky, self.thrust, self.on_deck, self.alive = [], [], [], [], []

    def capture(self, env, obs, alive) -> None:
        k = min(self.k, env.num_envs)
        uav, _ = env.world.drone_state()
        husky, _ = env.world.platform_state()
        self.uav.append(uav[:k].cpu().numpy())
        self.husky.append(husky[:k].cpu().numpy())
        self.thrust.append(env.world.thrust.numpy()[:k].copy())
        on_deck = env.obs_layouts["critic"].get(obs["critic"][:k], "on_deck")[:, 0]
        self.on_deck.append(on_deck.cpu().numpy() > 0.5)
        self.alive.append(alive[:k].cpu().numpy().copy())

    start = lambda self, env, obs: self.capture(env, obs, torch.ones(env.num_envs, dtype=torch.bool))  # noqa: E731
    step = capture


class UsdObserver(_FirstTrials):
    """The first K trials as an animated USD stage (poses held after a trial ends)."""

    def __init__(self, path: str, k: int):
        super().__init__(k)
        self.path = path

    def finish(self, records) -> None:
        from uav_warp.usd.recorder import RolloutRecorder

        k = self.uav[0].shape[0]
        rec = RolloutRecorder(self.path, self.quad, self.husky_params, k, fps=self.fps)
        uav, husky = self.uav[0].copy(), self.husky[0].copy()
        for t in range(len(self.uav)):
            live = self.alive[t]
            uav[live], husky[live] = self.uav[t][live], self.husky[t][live]
            thrust = np.where(live[:, None], self.thrust[t], 0.0)
            rec.record(uav, husky, thrust, self.on_deck[t] & live)
        rec.close([_outcome(records, i) for i in range(k)])

    def start(self, env, obs) -> None:
        self.quad, self.husky_params, self.fps = env.cfg.quadrotor, env.cfg.husky, 1.0 / env.cfg.sim.dt
        super().start(env, obs)


class PlotObserver(_FirstTrials):
    """3D and top-down paths of the first K trials with their touchdown points."""

    def __init__(self, path: str, k: int, title: str):
        super().__init__(k)
        self.path, self.title = path, title

    def finish(self, records) -> None:
        from .plots import plot_landing_paths

        alive = np.stack(self.alive)
        uav = np.stack(self.uav)[..., :3]
        deck = np.stack(self.husky)[..., :2]
        on = np.stack(self.on_deck) & alive
        touch = [tuple(uav[np.argmax(on[:, i]), i]) if on[:, i].any() else None for i in range(uav.shape[1])]
        plot_landing_paths(self.path, uav, deck, alive, touch, [_outcome(records, i) for i in range(uav.shape[1])],
                           self.title)


class VideoObserver(_FirstTrials):
    """The first K trials as a headless animation (:func:`tasks.evaluation.video.render_landings`)."""

    def __init__(self, path: str, k: int, title: str):
        super().__init__(k)
        self.path, self.title = path, title

    def start(self, env, obs) -> None:
        q, h = env.cfg.quadrotor, env.cfg.husky
        self.arms, self.deck_size, self.deck_height, self.dt = np.array(q.rotor_positions()), h.deck_size, \
            h.deck_height, env.cfg.sim.dt
        super().start(env, obs)

    def finish(self, records) -> None:
        from .video import render_landings

        k = self.uav[0].shape[0]
        render_landings(self.path, np.stack(self.uav), np.stack(self.husky), np.stack(self.alive),
                        [_outcome(records, i) for i in range(k)], self.arms, self.deck_size, self.deck_height,
                        self.dt, title=self.title)

