"""``LandingRunner``: rsl_rl's ``OnPolicyRunner`` with crash-safe checkpoints that resume exactly.

A checkpoint (``model_<it>.pt``) is written atomically (:mod:`uav_warp.atomic`: a run killed while saving keeps
its previous checkpoint intact) and holds, besides rsl_rl's model and optimizer state, a ``resume`` entry: the
env's state (:meth:`tasks.landing.LandingEnv.state_dict`: every per-env buffer, random stream and body state),
the torch / numpy / Python random states and the recurrent models' hidden states. Loading such a checkpoint
restores all of it and continues with the iteration after the saved one, so that on the CPU with the XPBD solver a
run of N iterations resumed for M more ends bit-identical to an uninterrupted run of N + M iterations. A checkpoint
without that entry (an older file, or another env) resumes the weights and optimizer only, as rsl_rl does, and
also continues with the iteration after the saved one.
"""

from __future__ import annotations

import random

import numpy as np
import torch
from rsl_rl.runners import OnPolicyRunner

from rl.checkpoint import read_checkpoint_file
from rl.console import CompactLogger, quiet
from uav_warp.atomic import atomic_path

RESUME_KEY = "resume"


def _models(alg) -> dict[str, torch.nn.Module]:
    return {"actor": alg._raw_actor, "critic": alg._raw_critic}


def detached_copy(x, device):
    """A detached copy on ``device`` of a tensor, a tuple / list of them (an LSTM state) or None."""
    if x is None:
        return None
    if isinstance(x, (tuple, list)):
        return type(x)(detached_copy(v, device) for v in x)
    return x.detach().to(device).clone()


class LandingRunner(OnPolicyRunner):
    """``OnPolicyRunner`` whose checkpoints are written atomically and carry what an exact resume needs, and whose
    console output is one line per iteration unless ``verbose`` (:class:`rl.console.CompactLogger`)."""

    resumed_exactly = False
    """True after :meth:`load` restored a checkpoint's env and random states (then learn() must not randomise the
    episode lengths again)."""

    def __init__(self, env, train_cfg: dict, log_dir: str | None = None, device: str = "cpu",
                 verbose: bool = False) -> None:
        with quiet(not verbose):  # rsl_rl prints the observation sets and both models while it builds them
            super().__init__(env, train_cfg, log_dir, device)
        self.logger = CompactLogger(log_dir=log_dir, cfg=self.cfg, env_cfg=self.env.cfg, num_envs=self.env.num_envs,
                                    is_distributed=self.is_distributed, gpu_world_size=self.gpu_world_size,
                                    gpu_global_rank=self.gpu_global_rank, device=self.device, verbose=verbose)

    def save(self, path: str, infos: dict | None = None) -> None:
        saved = self.alg.save()
        saved["iter"] = self.current_learning_iteration
        saved["infos"] = infos
        saved[RESUME_KEY] = self._resume_state()
        with atomic_path(path) as tmp:
            torch.save(saved, tmp)
        self.logger.save_model(path, self.current_learning_iteration)

    def load(self, path: str, load_cfg: dict | None = None, strict: bool = True, map_location: str | None = None):
        loaded = read_checkpoint_file(path, map_location=map_location)  # weights_only: no code runs
        if self.alg.load(loaded, load_cfg, strict):
            # ``iter`` is the last complete iteration (rsl_rl saves after an iteration's update): continue with the
            # next one, whether or not the env and random states are restored below.
            self.current_learning_iteration = loaded["iter"] + 1
        state = loaded.get(RESUME_KEY)
        if state is not None and load_cfg is None and self._restore(state):
            self.resumed_exactly = True
        return loaded["infos"]

    # -- what an exact resume needs ------------------------------------------------------------------

    def _resume_state(self) -> dict:
        env_state = self.env.state_dict() if hasattr(self.env, "state_dict") else None
        hidden = {}
        for name, model in _models(self.alg).items():
            if hasattr(model, "get_hidden_state"):
                hidden[name] = detached_copy(model.get_hidden_state(), "cpu")
        return {
            "env": env_state,
            "hidden": hidden,
            "torch_rng": torch.get_rng_state(),
            "cuda_rng": torch.cuda.get_rng_state_all() if torch.cuda.is_available() else None,
            "numpy_rng": np.random.get_state(),
            "python_rng": random.getstate(),
        }

    def _restore(self, state: dict) -> bool:
        """Restore env, hidden and random states; False (nothing restored) if the env cannot take the state."""
        if state.get("env") is None or not hasattr(self.env, "load_state_dict"):
            return False
        try:
            self.env.load_state_dict(state["env"])
        except ValueError as e:
            print(f"[train] --resume: env state not restored ({e}); resuming weights and optimizer only")
            return False
        for name, model in _models(self.alg).items():
            if name in state["hidden"] and hasattr(model, "rnn"):
                model.rnn.hidden_state = detached_copy(state["hidden"][name], self.device)
        # the generators take CPU byte tensors; a checkpoint loaded with map_location="cuda:0" holds CUDA ones
        torch.set_rng_state(state["torch_rng"].cpu())
        if state.get("cuda_rng") is not None and torch.cuda.is_available():
            torch.cuda.set_rng_state_all([s.cpu() for s in state["cuda_rng"]])
        np.random.set_state(state["numpy_rng"])
        random.setstate(state["python_rng"])
        return True


__all__ = ["LandingRunner", "RESUME_KEY"]
