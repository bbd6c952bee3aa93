"""Named training recipes (rl.recipes): what ``uav-warp-train`` resolves without and with ``--recipe``, that
``--print_config`` builds nothing, that command-line options land on the recipe's values, that each committed
recipe resolves to exactly the configuration stored in its checkpoint, and that a run folder stands for its pick."""

import dataclasses
import json
import os
import shutil

import pytest

from rl import recipes
from rl.checkpoint import CheckpointError, load_checkpoint, policy_path
from rl.configs import make_agent_cfg
from rl.cli import export_policy, play, train
from tasks import landing
from tasks.landing import LandingEnvCfg

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
MANIFEST = os.path.join(ROOT, "checkpoints", "MANIFEST.json")


def _printed(argv, capsys, monkeypatch):
    """``uav-warp-train <argv> --print_config``'s JSON, with building an env made an error."""

    def no_env(*args, **kwargs):
        raise AssertionError("--print_config built an env")

    monkeypatch.setattr(landing.LandingEnv, "__init__", no_env)
    assert train.main([*argv, "--print_config", "--device", "cpu"]) == 0
    return json.loads(capsys.readouterr().out)


def test_the_default_recipe_is_robust_and_print_config_builds_no_env(capsys, monkeypatch):
    cfg = _printed([], capsys, monkeypatch)
    assert recipes.DEFAULT_RECIPE == "robust" and cfg["recipe"] == "robust"
    assert (cfg["algo"], cfg["scenario"], cfg["task"], cfg["num_envs"], cfg["max_iterations"]) == (
        "rpo_full", "robust", "soft_landing", 4096, 1000)
    assert cfg["imitation"]["teacher"] == "lee_ekf:gated" and cfg["imitation"]["rl_coef"] == 300
    assert cfg["curriculum"]["stages"] == [{"iteration": 500, "env": {"soft_landing": {"safe_landing_bonus": 800}}}]
    assert cfg["validation"]["scenarios"] == ["mdp", "flicker_0.3", "flicker_0.5", "noise_0.2"]
    assert (cfg["validation"]["metric"], cfg["validation"]["every"], cfg["validation"]["start"]) == (
        "safe_landings", 50, 500)
    assert cfg["agent"]["algorithm"]["learning_rate"] == 1e-4 and cfg["agent"]["algorithm"]["desired_kl"] == 0.002
    assert cfg["env"]["land_detect"]["enabled"] is True  # the soft_landing task's settings are in the env config
    # the actor starts at the env's hover command
    hover = LandingEnvCfg().quadrotor.hover_action
    assert cfg["agent"]["actor"]["distribution_cfg"]["init_mean"] == pytest.approx(hover)


def test_the_paper_recipe_is_the_reference_protocol(capsys, monkeypatch):
    cfg = _printed(["--recipe", "paper"], capsys, monkeypatch)
    assert (cfg["recipe"], cfg["algo"], cfg["scenario"], cfg["task"], cfg["num_envs"], cfg["max_iterations"]) == (
        "paper", "rpo_full", "mdp", "paper", 4096, 1000)
    assert cfg["agent"]["std_ceiling"] == [[500, 2.0], [700, 0.6]]
    assert cfg["imitation"] is None and cfg["curriculum"] is None
    assert cfg["validation"]["scenarios"] == ["mdp"] and cfg["validation"]["metric"] == "successes"
    assert cfg["env"]["land_detect"]["enabled"] is False and cfg["env"]["sensors"]["flicker_p"] == 0.0
    assert cfg["agent"]["algorithm"]["learning_rate"] == 1e-3


def test_options_change_only_their_part_of_the_recipe(capsys, monkeypatch):
    cfg = _printed(["--num_envs", "64", "--seed", "5", "--agent", "algorithm.learning_rate=3e-4",
                    "--env", "spawn_radius=2.0", "--bc", "rl_coef=100", "--curriculum", "7:soft_landing.rest_bonus=1",
                    "--eval_every", "10", "--eval_scenarios", "mdp"], capsys, monkeypatch)
    assert cfg["num_envs"] == 64 and cfg["seed"] == 5 and cfg["agent"]["seed"] == 5
    assert cfg["agent"]["algorithm"]["learning_rate"] == 3e-4
    assert cfg["agent"]["algorithm"]["desired_kl"] == 0.002  # the recipe's other agent key kept
    assert cfg["env"]["spawn_radius"] == 2.0 and cfg["env"]["land_detect"]["enabled"] is True
    assert cfg["imitation"]["rl_coef"] == 100 and cfg["imitation"]["teacher_join_descent"] is True
    assert cfg["curriculum"]["stages"] == [{"iteration": 7, "env": {"soft_landing": {"rest_bonus": 1}}}]
    assert cfg["validation"]["every"] == 10 and cfg["validation"]["scenarios"] == ["mdp"]
    assert cfg["validation"]["metric"] == "safe_landings"  # not given: the recipe's
    # repeated lists add up (argparse "extend"), the later value of a key winning
    twice = _printed(["--recipe", "paper", "--agent", "algorithm.learning_rate=3e-4", "--env", "spawn_radius=2.0",
                      "--agent", "std_ceiling=null", "algorithm.learning_rate=5e-4", "--env", "sim.solver=mujoco"],
                     capsys, monkeypatch)
    assert twice["agent"]["algorithm"]["learning_rate"] == 5e-4 and "std_ceiling" not in twice["agent"]
    assert twice["env"]["spawn_radius"] == 2.0 and twice["env"]["sim"]["solver"] == "mujoco"
    off = _printed(["--teacher", "none", "--curriculum", "none", "--eval_every", "0"], capsys, monkeypatch)
    assert off["imitation"] is None and off["curriculum"] is None and off["validation"] is None
    assert off["scenario"] == "robust" and off["agent"]["algorithm"]["learning_rate"] == 1e-4


def test_recipes_are_listed_in_help_one_line_each(capsys):
    with pytest.raises(SystemExit):
        train.main(["--help"])
    out = capsys.readouterr().out
    for r in recipes.RECIPES.values():
        assert any(line.split() and line.split()[0] == r.name and r.summary in line for line in out.splitlines())


def test_recipe_objects_are_typed_and_validated():
    opts = recipes.PAPER.train_options(seed=3, device="cpu")
    assert opts.evaluation.scenarios == ("mdp",)  # empty validation scenarios: the training scenario
    assert opts.recipe == "paper" and opts.seed == 3 and opts.imitation is None
    short = dataclasses.replace(recipes.ROBUST, max_iterations=20, num_envs=32)
    assert recipes.resolved_config(short.train_options())["max_iterations"] == 20
    with pytest.raises(ValueError, match="unknown recipe 'fast'; valid: robust, paper"):
        recipes.get_recipe("fast")
    with pytest.raises(ValueError, match="task"):
        dataclasses.replace(recipes.PAPER, task="hover").train_options()
    # the curriculum's stages apply from their iteration on
    opts = recipes.ROBUST.train_options(device="cpu")
    assert recipes.resolve_env_cfg(opts, 499).soft_landing.safe_landing_bonus == 200.0
    assert recipes.resolve_env_cfg(opts, 500).soft_landing.safe_landing_bonus == 800.0


def _flat(d, prefix=""):
    out = {}
    for k, v in d.items():
        if isinstance(v, dict) and v:
            out.update(_flat(v, f"{prefix}{k}."))
        else:
            out[prefix + k] = v
    return out


def _same(a, b):
    return json.dumps(a, sort_keys=True) == json.dumps(b, sort_keys=True)


ENTRY_RECORDED_ENV_KEYS = ("obs_frame",)
"""Env keys a manifest entry records itself where its checkpoint's env config predates them."""

STORED_CLASS_NAMES = {"PPO": "rl.algorithm:LandingPPO"}
"""Algorithm class names stored before the project's subclass of rsl_rl's PPO (the same update, with the loss-term
and update-callback extension points) -> today's name."""


def test_every_manifest_command_resolves_to_the_config_in_its_checkpoint():
    """Every manifest entry's ``train_command`` is a recipe command, and that recipe with the command's options
    resolves to the env config (at the kept iteration: the curriculum applied) and the agent config the checkpoint
    stores, key by key. Env keys the stored file lacks (added since) hold the entry's recorded value
    (:data:`ENTRY_RECORDED_ENV_KEYS`) or today's default; agent keys it lacks must be ones the command leaves at the
    algorithm's default; a resumed run stores the iterations left after the resume; rsl_rl's own additions
    (multi_gpu) are not the recipe's."""
    entries = json.load(open(MANIFEST))["checkpoints"]
    assert "rpo_full_robust" in entries and entries["rpo_full_mdp"]["recipe"] == "paper"
    defaults = _flat(LandingEnvCfg().to_dict())
    for name, e in entries.items():
        argv = e["train_command"].split()
        assert argv[:3] == ["uav-warp-train", "--recipe", e["recipe"]], name
        argv = [a for a in argv[1:]]
        argv[argv.index("--device") + 1] = "cpu"
        opts = train.parse_args(argv)
        ckpt = load_checkpoint(os.path.join(ROOT, "checkpoints", e["file"]))
        env = _flat(recipes.resolve_env_cfg(opts, e["checkpoint_iteration"]).to_dict())
        stored = _flat(ckpt["env_cfg"])
        for key, value in env.items():
            if key in stored:
                want = stored[key]
            else:
                want = e[key] if key in ENTRY_RECORDED_ENV_KEYS else defaults[key]
            assert _same(value, want), f"{name}: env {key} resolves to {value!r}, the checkpoint has {want!r}"
        assert set(stored) <= set(env), f"{name}: stored env keys the recipe lacks: {set(stored) - set(env)}"
        agent = _flat(json.loads(json.dumps(recipes.resolve_agent_cfg(opts, recipes.resolve_env_cfg(opts)))))
        if "resumed_at_iteration" in e:
            agent["max_iterations"] = opts.max_iterations - e["resumed_at_iteration"] - 1
        stored = {k: v for k, v in _flat(ckpt["agent_cfg"]).items() if k != "multi_gpu"}
        if "algorithm.class_name" in stored:
            stored["algorithm.class_name"] = STORED_CLASS_NAMES.get(stored["algorithm.class_name"],
                                                                    stored["algorithm.class_name"])
        assert set(stored) <= set(agent), f"{name}: stored agent keys the recipe lacks: {set(stored) - set(agent)}"
        base = _flat(json.loads(json.dumps(make_agent_cfg(opts.algo))))
        for key, value in agent.items():
            want = stored[key] if key in stored else base.get(key)
            assert _same(value, want), f"{name}: agent {key} resolves to {value!r}, stored {want!r}"


def test_a_run_folder_stands_for_its_validation_pick(tmp_path, capsys):
    run = tmp_path / "run"
    run.mkdir()
    with pytest.raises(CheckpointError, match="policy_best.pt"):
        policy_path(str(run))
    shutil.copy(os.path.join(ROOT, "checkpoints", "rpo_full_mdp.pt"), run / "policy_small.pt")
    assert policy_path(str(run)) == str(run / "policy_small.pt")
    shutil.copy(os.path.join(ROOT, "checkpoints", "rpo_full_robust.pt"), run / "policy_best.pt")
    assert load_checkpoint(str(run))["path"] == str(run / "policy_best.pt")
    result = play.main(["--checkpoint", str(run), "--trials", "2", "--seed", "1", "--device", "cpu",
                        "--episode_length_s", "0.2", "--quiet"])
    assert result["scenarios"]["mdp"]["trials"] == 2 and (run / "play" / "play.json").is_file()
    assert result["checkpoint"] == str(run / "policy_best.pt")
    paths = export_policy.main(["--checkpoint", str(run), "--out", str(tmp_path / "deploy")])
    contract = json.load(open(paths["contract"]))
    assert contract["landing_detection"] is not None  # the robust pick (soft landing), not the MDP policy
