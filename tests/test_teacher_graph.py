"""The teacher on static buffers (:mod:`rl.teacher_graph`, ``ImitationCfg.graph_teacher``)."""

from __future__ import annotations

import pytest
import torch

from rl.imitation import TeacherLabelEnv, imitation_cfg, make_teacher
from rl.imitation_cfg import ImitationCfg
from rl.recipes import ROBUST
from rl.teacher_graph import GraphedTeacher, tensor_attributes
from tasks import make_env

pytestmark = pytest.mark.usefixtures("single_torch_thread")


def _env(num_envs: int = 12):
    overrides = {**ROBUST.train_options().env_overrides, "episode_length_s": 0.3}  # several resets per env
    return make_env(scenario="robust", num_envs=num_envs, device="cpu", seed=0, **overrides)


def test_the_teacher_on_static_buffers_acts_as_the_eager_teacher():
    """Fed the same observations (TensorDicts, as the cloning and the labelling env pass them), dones and applied
    actions, the teacher whose tensors live in static slots gives the eager teacher's actions bit for bit over
    resets, and every tensor stays in its slot (what a replayed CUDA graph reads and writes)."""
    env = _env()
    planner = ROBUST.imitation.planner_params()
    eager = make_teacher(env, ROBUST.imitation.teacher, planner, graphed=False)
    graphed = make_teacher(env, ROBUST.imitation.teacher, planner, graphed=True)
    assert isinstance(graphed, GraphedTeacher) and graphed.graphs.cuda is False
    names = {name for _, name in tensor_attributes(graphed.ctrl)}
    assert {"q", "omega", "motor", "x", "P", "phase"} <= names  # the controller's, the filter's and the planner's
    obs = env.reset()
    eager.reset()
    graphed.reset()
    ended = 0
    for k in range(80):
        a, b = eager(obs), graphed(obs)
        assert torch.equal(a, b), f"step {k}"
        actions = (a + 0.3 * torch.randn_like(a)).clamp(-1.0, 1.0)  # another pilot flies: applied() matters
        eager.applied(actions)
        graphed.applied(actions)
        obs, _, dones, _ = env.step(actions)
        eager.reset(dones)
        graphed.reset(dones)
        ended += int(dones.sum())
    assert ended >= 12 * 2 and graphed.bound()
    assert torch.equal(graphed.phase, eager.phase)  # other attributes read through to the controller


def test_the_labelling_env_and_the_option_choose_the_graphed_teacher():
    env = _env(4)
    assert isinstance(TeacherLabelEnv(env, "lee_ekf:gated", graphed=True).teacher, GraphedTeacher)
    assert not isinstance(TeacherLabelEnv(env, "lee_ekf:gated").teacher, GraphedTeacher)  # by default: CPU, eager
    assert not isinstance(TeacherLabelEnv(env, "lee_ekf:gated", graphed=False).teacher, GraphedTeacher)
    assert ImitationCfg().graph_teacher is None  # on a CUDA device, off on the CPU
    assert "graph_teacher" not in ImitationCfg().to_dict()  # stored configs read the same
    for value in (True, False):
        forced = imitation_cfg("lee_ekf:gated", graph_teacher=value)
        assert forced.graph_teacher is value and forced.to_dict()["graph_teacher"] is value
    with pytest.raises(ValueError, match="graph_teacher"):
        imitation_cfg("lee_ekf:gated", graph_teacher=3).validate()
