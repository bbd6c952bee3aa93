"""Bad inputs: every CLI option and config field with a wrong type, range or name gives one line naming it.

Each case runs a program's option parsing in-process and asserts exit status 2 and a single stderr line that
names the option (no traceback, no usage block); library entry points (``make_env``, ``env.step``,
``make_agent_cfg``) raise ``ValueError`` / ``TypeError`` naming the field.
"""

from __future__ import annotations

import os

import pytest
import torch

from rl.cli import benchmark, export_policy, export_usd, pick_checkpoint, play, robustness, soak, tables, train
from rl.configs import make_agent_cfg
from tasks import make_env

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
CKPT = os.path.join(ROOT, "checkpoints", "rpo_mdp.pt")
MANIFEST = os.path.join(ROOT, "checkpoints", "MANIFEST.json")


@pytest.fixture(scope="module")
def bad_files(tmp_path_factory):
    d = tmp_path_factory.mktemp("bad")
    (d / "empty.pt").write_bytes(b"")
    (d / "garbage.pt").write_bytes(b"this is not a checkpoint" * 10)
    torch.save([1, 2, 3], d / "list.pt")
    torch.save({"weights": torch.zeros(2)}, d / "foreign.pt")
    (d / "bad.toml").write_text("[quadrotor]\nmass = 'heavy'\n")
    (d / "logdir").mkdir()
    (d / "moved").mkdir()
    torch.save({"actor_state_dict": {}, "critic_state_dict": {}, "optimizer_state_dict": {}, "iter": 3},
               d / "moved" / "model_3.pt")  # a full checkpoint moved away from its run's params/
    (d / "policy.onnx").write_bytes(b"\x08\x07onnx")
    return d


# (program, argv, text the one-line error must contain); "{bad}" is the folder of bad files
BC = ["--recipe", "paper", "--teacher", "lee_ekf:gated", "--bc"]
"""A paper-recipe run with a teacher, then its ``--bc`` items."""

CASES = [
    (train, ["--num_envs", "0"], "--num_envs"),
    (train, ["--num_envs", "four"], "--num_envs"),
    (train, ["--algo", "sac"], "--algo"),
    (train, ["--scenario", "flicker_1.5"], "--scenario"),
    (train, ["--scenario", "fog"], "--scenario"),
    (train, ["--task", "acrobatics"], "--task"),
    (train, ["--task", "soft_landing", "--env", "land_detect.settle_time=0"], "--env"),
    (train, ["--env", "reward=gentle"], "--env"),
    (train, ["--max_iterations", "-1"], "--max_iterations"),
    (train, ["--logger", "mlflow"], "--logger"),
    (train, ["--episode_length_s", "-1"], "--episode_length_s"),
    (train, ["--device", "tpu"], "--device"),
    (train, ["--env", "spawn_radiuss=1"], "spawn_radiuss"),
    (train, ["--env", "spawn_radius=big"], "spawn_radius"),
    (train, ["--env", "sim={...}"], "sim"),
    (train, ["--env", "sim.solver=7"], "sim.solver"),
    (train, ["--env", "quadrotor.mass=heavy"], "quadrotor.mass"),
    (train, ["--env", "quadrotor.masss=2.0"], "quadrotor"),
    (train, ["--env", "noequals"], "--env"),
    (train, ["--recipe", "paper", "--bc", "iterations=5"], "--bc"),
    (train, ["--teacher", "none", "--bc", "rl_coef=1"], "--bc"),
    (train, ["--recipe", "fast"], "--recipe"),
    (train, ["--recipe", "paper", "--curriculum", "5:soft_landing.rest_bonus=1"], "--curriculum"),
    (train, ["--curriculum", "none", "--curriculum_warmup", "3"], "--curriculum_warmup"),
    (train, ["--curriculum", "five:soft_landing.rest_bonus=1"], "--curriculum"),
    (train, ["--eval_scenarios", "fog"], "--eval_scenarios"),
    (train, ["--recipe", "paper", "--eval_every", "0", "--eval_seed", "3"], "--eval_seed"),
    (train, ["--teacher", "policy"], "--teacher"),
    (train, ["--teacher", "autopilot"], "--teacher"),
    (train, [*BC, "iterations=-1"], "--bc"),
    (train, [*BC, "iterations=0"], "--bc"),  # neither cloning nor an RL term
    (train, [*BC, "rl_coef=-1"], "--bc"),
    (train, [*BC, "rl_coef=abc"], "--bc"),
    (train, [*BC, "rl_coef_decay_iterations=-2"], "--bc"),
    (train, [*BC, "iterations=2.5"], "--bc"),
    (train, [*BC, "epochs=0"], "--bc"),
    (train, [*BC, "learning_rate=0"], "--bc"),
    (train, [*BC, "action_std=5"], "--bc"),
    (train, [*BC, "teacher_join_descent=maybe"], "--bc"),
    (train, [*BC, "teacher_join_descent=true", "teacher_join_speed=9"], "--bc"),
    (train, [*BC, "teacher_join_speed=0.3"], "--bc"),
    (train, [*BC, "teacher_join_descent=true", "teacher_join_speed=0.2",
             "teacher_join_speed_gain=-1"], "--bc"),
    (train, [*BC, "teacher_join_descent=true", "teacher_join_speed_gain=0.5"], "--bc"),
    (train, [*BC, "critic_warmup=-1"], "--bc"),
    (train, [*BC, "teacher_share_final=1.5"], "--bc"),
    (train, [*BC, "teacher_decay_iterations=-3"], "--bc"),
    (train, [*BC, "iteratons=5"], "--bc"),
    (train, [*BC, "noequals"], "--bc"),
    (train, ["--agent", "algorithm.gama=0.9"], "--agent"),
    (train, ["--agent", "actor.hidden_dims=64"], "actor.hidden_dims"),
    (train, ["--agent", "algorithm.learning_rate=abc"], "algorithm.learning_rate"),
    (train, ["--agent", "num_steps_per_env=2.5"], "num_steps_per_env"),
    (train, ["--resume", "/nonexistent/model_1.pt"], "--resume"),
    (train, ["--resume", "{bad}/garbage.pt"], "--resume"),
    (train, ["--resume", CKPT], "--resume"),
    (train, ["--init_from", "{bad}/empty.pt"], "--init_from"),
    (train, ["--init_from", "{bad}/list.pt"], "--init_from"),
    (train, ["--init_from", "{bad}/foreign.pt"], "--init_from"),
    (train, ["--init_from", CKPT, "--resume", CKPT], "--init_from"),
    (play, [], "--checkpoint"),
    (play, ["--checkpoint", "{bad}/garbage.pt"], "--checkpoint"),
    (play, ["--checkpoint", "{bad}/foreign.pt"], "--checkpoint"),
    (play, ["--checkpoint", CKPT, "--trials", "0"], "--trials"),
    (play, ["--checkpoint", CKPT, "--scenarios", "rain"], "--scenarios"),
    (play, ["--checkpoint", CKPT, "--scenarios", ","], "--scenarios"),
    (play, ["--checkpoint", CKPT, "--controller", "pid"], "--controller"),
    (play, ["--checkpoint", CKPT, "--env", "num_envs=8"], "num_envs"),
    (play, ["--checkpoint", CKPT, "--env", "trajectory_set=train"], "trajectory_set"),
    (play, ["--checkpoint", CKPT, "--env", "obs_frame=body"], "obs_frame"),
    (play, ["--checkpoint", CKPT, "--env", "spawn_radius=big"], "spawn_radius"),
    (play, ["--checkpoint", CKPT, "--usd", "x.obj"], "--usd"),
    (play, ["--checkpoint", CKPT, "--usd_envs", "0"], "--usd_envs"),
    (play, ["--checkpoint", CKPT, "--episode_length_s", "0"], "--episode_length_s"),
    (play, ["--checkpoint", CKPT, "--device", "cuda:x"], "--device"),
    (pick_checkpoint, ["--log_dir", "{bad}/logdir", "--scenario", "flicker_x"], "--scenario"),
    (pick_checkpoint, ["--log_dir", "{bad}/logdir", "--scenario", "mdp", "--trials", "0"], "--trials"),
    (pick_checkpoint, ["--log_dir", "{bad}/logdir", "--scenario", "mdp", "--every", "0"], "--every"),
    (pick_checkpoint, ["--log_dir", "{bad}/none", "--scenario", "mdp"], "--log_dir"),
    (pick_checkpoint, ["--log_dir", "{bad}/logdir", "--scenario", "mdp"], "--log_dir"),
    (pick_checkpoint, ["--log_dir", "{bad}/logdir", "--scenario", "mdp", "--incumbent", "{bad}/empty.pt"],
     "--incumbent"),
    (tables, ["--out", "{bad}/t", "--ppo", "{bad}/none.json"], "--ppo"),
    (tables, ["--out", "{bad}/t", "--manifest", "{bad}/garbage.pt"], "--manifest"),
    (tables, ["--out", "{bad}/t", "--curves", "{bad}/none.tfevents"], "--curves"),
    (tables, ["--out", "{bad}/t", "--summaries", "{bad}/none"], "--summaries"),
    (tables, ["--out", "{bad}/t", "--trials", "0"], "--trials"),
    (tables, [], "--out"),
    (tables, ["--out", "{bad}/t", "--manifest", MANIFEST, "--entries", "rpo_nope"], "--entries"),
    (tables, ["--out", "{bad}/t", "--manifest", MANIFEST, "--entries", "rpo_full_robust"], "--entries"),
    (benchmark, ["--num_envs", "a,b"], "--num_envs"),
    (benchmark, ["--num_envs", "0"], "--num_envs"),
    (benchmark, ["--steps", "0"], "--steps"),
    (benchmark, ["--repeats", "0"], "--repeats"),
    (benchmark, ["--validation", "no_such.pt"], "--validation"),
    (benchmark, ["--validation", "no_such.pt", "--eval_trials", "0"], "--eval_trials"),
    (benchmark, ["--validation", "no_such.pt", "--train"], "--validation"),
    (benchmark, ["--device", "gpu"], "--device"),
    (benchmark, ["--scenarios", "windy"], "--scenarios"),
    (benchmark, ["--train", "--algos", "sac"], "--algos"),
    (benchmark, ["--train", "--iterations", "0"], "--iterations"),
    (benchmark, ["--compare_env", "sim.no_such_option=1"], "--compare_env"),
    (benchmark, ["--compare_env", "sim.substeps=0"], "--compare_env"),
    (benchmark, ["--train", "--compare_env", "sim.deterministic_contacts=true"], "--compare_env"),
    (export_usd, ["--out", "{bad}/usd", "--quadrotor", "{bad}/none.toml"], "--quadrotor"),
    (export_usd, ["--out", "{bad}/usd", "--quadrotor", "{bad}/bad.toml"], "--quadrotor"),
    (soak, ["--num_envs", "0"], "--num_envs"),
    (soak, ["--steps", "0"], "--steps"),
    (soak, ["--fault_fraction", "1.5"], "--fault_fraction"),
    (soak, ["--fault_rate", "-0.1"], "--fault_rate"),
    (soak, ["--time_limit_s", "0"], "--time_limit_s"),
    (soak, ["--scenarios", "rain"], "rain"),
    (soak, ["--device", "gpu"], "gpu"),
    (play, ["--checkpoint", CKPT, "--video", "landings.avi"], "--video must end in .gif or .mp4"),
    (play, ["--checkpoint", CKPT, "--video", "l.gif", "--video_trials", "9"], "--video_trials must be in [1, 8]"),
    (play, ["--checkpoint", CKPT, "--video", "{bad}/logdir"], "--video"),
    (play, ["--checkpoint", "{bad}/moved/model_3.pt"], "without params/agent.json"),
    (robustness, ["--policy", "x={bad}/policy.onnx", "--out", "{bad}/rob"], "--policy x"),
    (robustness, ["--policy", "x={bad}/none.pt", "--out", "{bad}/rob"], "--policy x"),
    # one seed rule for every tool: an int in [0, 2**31 - 1]
    (play, ["--checkpoint", CKPT, "--seed", "-1"], "--seed must be an int in [0, 2147483647]"),
    (play, ["--checkpoint", CKPT, "--seed", "99999999999999999999"], "--seed must be an int in [0, 2147483647]"),
    (train, ["--seed", "-1"], "--seed must be an int in [0, 2147483647]"),
    (train, ["--eval_seed", "-3"], "--eval_seed"),
    (soak, ["--seed", "-1"], "--seed"),
    # output paths that cannot be written fail before anything runs
    (play, ["--checkpoint", CKPT, "--out", "/proc/uav_warp_x"], "--out /proc/uav_warp_x: cannot write"),
    (play, ["--checkpoint", CKPT, "--out", "{bad}/bad.toml"], "is not a directory"),
    (play, ["--checkpoint", CKPT, "--plot", "{bad}/bad.toml/plots"], "--plot"),
    (play, ["--checkpoint", CKPT, "--usd", "{bad}/logdir"], "--usd"),
    (play, ["--checkpoint", CKPT, "--usd", "/proc/uav_warp_x/roll.usda"], "--usd"),
    (train, ["--log_dir", "{bad}/bad.toml"], "--log_dir"),
    (train, ["--log_dir", "/proc/uav_warp_x"], "--log_dir"),
    (soak, ["--out", "{bad}/logdir"], "--out"),
    (benchmark, ["--out", "/proc/uav_warp_x/b.json"], "--out"),
    (tables, ["--out", "{bad}/bad.toml"], "--out"),
    (export_usd, ["--out", "/proc/uav_warp_x"], "--out"),
    (export_policy, ["--checkpoint", CKPT, "--out", "{bad}/bad.toml"], "--out"),
    (robustness, ["--policy", f"p={CKPT}", "--out", "/proc/uav_warp_x"], "--out"),
]


@pytest.mark.parametrize("program, argv, text", CASES, ids=[f"{c[0].__name__.split('.')[-1]}:{' '.join(c[1])}"
                                                            for c in CASES])
def test_cli_bad_input_is_one_line_naming_the_option(program, argv, text, bad_files, capsys):
    argv = [a.replace("{bad}", str(bad_files)) for a in argv]
    if program is train:
        argv.append("--print_config")  # a case that parses fails at once instead of training
    with pytest.raises(SystemExit) as exc:
        program.main(argv)
    assert exc.value.code == 2
    err = capsys.readouterr().err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in err, err
    assert text in lines[0] and "error:" in lines[0], lines[0]


def test_a_missing_cuda_device_names_the_visible_ones(monkeypatch, capsys):
    monkeypatch.setattr(torch.cuda, "is_available", lambda: True)
    monkeypatch.setattr(torch.cuda, "device_count", lambda: 2)
    with pytest.raises(SystemExit):
        train.parse_args(["--device", "cuda:9"])
    line = capsys.readouterr().err.strip()
    assert "--device 'cuda:9'" in line and "visible: cuda:0, cuda:1" in line


@pytest.mark.parametrize("kwargs, text", [
    ({"num_envs": "4"}, "num_envs: expected int"),
    ({"num_envs": 2.5}, "num_envs: expected int"),
    ({"num_envs": True}, "num_envs: expected int"),
    ({"seed": "abc"}, "seed: expected int"),
    ({"spawn_radius": "big"}, "spawn_radius: expected float"),
    ({"spawn_height": (1.0,)}, "spawn_height: expected a list of 2"),
    ({"sim": {"solver": 3}}, "sim.solver: expected str"),
    ({"sim": {"substeps": 3}}, "SimCfg.substeps must be an even integer"),
    ({"quadrotor": {"mass": -1.0}}, "QuadrotorParams.mass"),
    ({"quadrotor": {"mas": 2.0}}, "'quadrotor.mas'"),
    ({"sensors": {"flicker_p": 1.5}}, "SensorCfg.flicker_p"),
    ({"spawn_radiuss": 1.0}, "spawn_radiuss"),
    ({"num_envs": 0}, "num_envs must be >= 1"),
    ({"scenario": 3}, "scenario: expected str"),
])
def test_make_env_rejects_wrong_types_and_ranges_naming_the_field(kwargs, text):
    kwargs = {"num_envs": 2, "device": "cpu", **kwargs}
    with pytest.raises(ValueError) as exc:
        make_env(**kwargs)
    assert text in str(exc.value) and "\n" not in str(exc.value)


@pytest.mark.parametrize("overrides, text", [
    ({"actor": {"hidden_dims": 64}}, "actor.hidden_dims: expected a list"),
    ({"algorithm": {"learning_rate": "abc"}}, "algorithm.learning_rate: expected float"),
    ({"algorithm": {"gama": 0.9}}, "gama"),
    ({"policy": {}}, "unknown AgentCfg option 'policy'"),
    ({"algorithm": {"optimizer": "lbfgs"}}, "algorithm.optimizer: expected one of adam, adamw, sgd, rmsprop"),
])
def test_agent_config_rejects_wrong_types_and_names(overrides, text):
    with pytest.raises(ValueError, match=None) as exc:
        make_agent_cfg("rpo_full", **overrides)
    assert text in str(exc.value)


def test_env_step_rejects_wrong_shape_naming_it():
    env = make_env("mdp", num_envs=2, device="cpu")
    with pytest.raises(ValueError, match=r"actions must have shape \(2, 4\)"):
        env.step(torch.zeros(3, 4))


def _typed_options():
    """(program, option) of every int / float option of every program."""
    out = []
    for program in (train, play, pick_checkpoint, tables, benchmark, export_usd, soak):
        parser = program.build_parser() if hasattr(program, "build_parser") else None
        if parser is None:
            continue
        for action in parser._actions:
            if action.type in (int, float) and action.option_strings:
                out.append((program, action.option_strings[0]))
    return out


TYPED = _typed_options()


@pytest.mark.parametrize("program, option", TYPED, ids=[f"{p.__name__.split('.')[-1]}:{o}" for p, o in TYPED])
def test_every_numeric_option_rejects_a_non_number_naming_it(program, option, capsys):
    required = {train: [], play: ["--checkpoint", CKPT], pick_checkpoint: ["--log_dir", ".", "--scenario", "mdp"],
                tables: ["--out", "x"], benchmark: [], export_usd: ["--out", "x"], soak: []}[program]
    with pytest.raises(SystemExit) as exc:
        program.main(required + [option, "not-a-number"])
    lines = capsys.readouterr().err.strip().splitlines()
    assert exc.value.code == 2 and len(lines) == 1 and option in lines[0], lines


def _config_fields():
    """Dotted names and annotations of every field of LandingEnvCfg and its nested configurations."""
    import dataclasses
    import typing

    from tasks import LandingEnvCfg

    out = []

    def walk(cls, prefix):
        for name, tp in typing.get_type_hints(cls).items():
            if dataclasses.is_dataclass(tp):
                walk(tp, f"{prefix}{name}.")
            else:
                out.append((f"{prefix}{name}", tp))

    walk(LandingEnvCfg, "")
    return out


FIELDS = _config_fields()


@pytest.mark.parametrize("dotted, tp", FIELDS, ids=[f for f, _ in FIELDS])
def test_every_config_field_rejects_a_wrong_type_naming_it(dotted, tp):
    """``make_env`` with a value of the wrong type for each field (a dict for a scalar, a string for a number or a
    flag, a number for a string or a list) raises naming the dotted field and the expected type."""
    wrong = "not-a-number" if tp in (int, float, bool) or "tuple" in str(tp) else 12345
    if "None" in str(tp) and tp is not str:
        wrong = {"not": "valid"}
    *parents, leaf = dotted.split(".")
    value = {leaf: wrong}
    for p in reversed(parents):
        value = {p: value}
    kwargs = {"num_envs": 2, "device": "cpu", **value}
    with pytest.raises(ValueError) as exc:
        make_env(**kwargs)
    assert f"{dotted}: expected" in str(exc.value), str(exc.value)


def test_every_config_field_rejects_an_unknown_name():
    from tasks import LandingEnvCfg

    for group in ("", "sim.", "sensors.", "quadrotor.", "husky."):
        key = f"{group}no_such_option".split(".")
        value = {key[-1]: 1} if len(key) == 1 else {key[0]: {key[1]: 1}}
        with pytest.raises(ValueError, match="no_such_option"):
            make_env(num_envs=2, device="cpu", **value)
    assert LandingEnvCfg().num_envs == 4096


def test_evaluate_names_its_arguments():
    from rl.evaluate import evaluate

    with pytest.raises(ValueError, match="trials must be an int >= 1"):
        evaluate(CKPT, ["mdp"], trials=0, seed=1, device="cpu")
    with pytest.raises(ValueError, match=r"seed must be an int in \[0, 2147483647\]"):
        evaluate(CKPT, ["mdp"], trials=1, seed=-1, device="cpu")
    with pytest.raises(ValueError, match="unknown scenario 'fog'"):
        evaluate(CKPT, "mdp,fog", trials=1, seed=1, device="cpu")  # a string is read as --scenarios reads it
    with pytest.raises(ValueError, match="seed must be an int"):
        make_env("mdp", num_envs=2, device="cpu", seed=-5)
