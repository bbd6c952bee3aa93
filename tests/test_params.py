"""Airframe/platform parameter files and validation; the benchmark tool runs."""

import json
import os
from pathlib import Path

import pytest

from uav_warp.params import HuskyParams, QuadrotorParams, default_husky, default_quadrotor


ASSETS_DIR = Path(__file__).resolve().parents[1] / "assets"


def test_the_asset_files_hold_the_built_in_defaults():
    q = default_quadrotor()
    assert QuadrotorParams.from_file(ASSETS_DIR / "x500.toml") == q == QuadrotorParams()
    assert HuskyParams.from_file(ASSETS_DIR / "husky.toml") == default_husky() == HuskyParams()
    assert 2.5 <= q.thrust_to_weight <= 3.5
    assert q.hover_thrust == pytest.approx(q.mass * 9.81 / 4)
    assert default_husky().deck_height == pytest.approx(0.377)


def test_custom_airframe_file(tmp_path):
    p = tmp_path / "heavy.toml"
    p.write_text("[quadrotor]\nmass = 3.0\nthrust_max = 20.0\n")
    q = QuadrotorParams.from_file(p)
    assert q.mass == 3.0 and q.thrust_max == 20.0 and q.arm_length == QuadrotorParams().arm_length
    p.write_text("[quadrotor]\nmas = 3.0\n")
    with pytest.raises(ValueError, match="unknown QuadrotorParams keys"):
        QuadrotorParams.from_file(p)


@pytest.mark.parametrize("field,value,match", [
    ("mass", 0.0, "mass"), ("inertia", (0.01, 0.01, 0.05), "triangle"), ("spin", (1, 1, 1, -1), "spin"),
    ("thrust_max", -1.0, "thrust_max"), ("tau_up", 0.0, "tau_up"),
])
def test_invalid_quadrotor_params_name_the_field(field, value, match):
    with pytest.raises(ValueError, match=match):
        QuadrotorParams(**{field: value})


def test_husky_needs_positive_mass():
    with pytest.raises(ValueError, match="mass"):
        HuskyParams(mass=0.0)


def test_benchmark_tool_runs_on_cpu(tmp_path):
    from rl.cli.benchmark import main

    out = tmp_path / "bench.json"
    res = main(["--num_envs", "4", "--steps", "2", "--repeats", "1", "--warmup", "1", "--device", "cpu",
                "--out", str(out), "--scenarios", "mdp,mdp_dr_wind_5_latency_40ms",
                "--compare_env", "sim.deterministic_contacts=true"])
    row = json.loads(out.read_text())["results"][0]
    assert row["num_envs"] == 4 and row["env_steps_per_s"] > 0 and row["raw_kernel_ms"] > 0
    assert res["results"][0]["env_vs_raw"] > 1
    assert row["scenario_step_ms"]["mdp_dr_wind_5_latency_40ms"] > 0
    assert row["scenario_vs_first"]["mdp_dr_wind_5_latency_40ms"] > 0
    assert row["scenario_vs_first"]["mdp + sim.deterministic_contacts=true"] > 0


def test_validation_benchmark_times_built_and_kept_envs(tmp_path):
    from rl.cli.benchmark import main

    out = tmp_path / "validation.json"
    robust = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "checkpoints",
                          "rpo_full_robust.pt")
    res = main(["--validation", robust, "--eval_scenarios", "mdp", "--eval_trials", "2",
                "--repeats", "1", "--device", "cpu", "--out", str(out)])
    assert json.loads(out.read_text()) == json.loads(json.dumps(res))
    assert len(res["fresh_s"]) == len(res["kept_s"]) == 1 and res["fresh_median_s"] > 0 and res["kept_median_s"] > 0
    assert res["same_results"] is True and res["kept_over_fresh"] > 0 and res["landed"] == {"mdp": 2}


@pytest.mark.slow
def test_training_profile_splits_an_iteration(tmp_path):
    from rl.cli.benchmark import main

    out = tmp_path / "train.json"
    res = main(["--train", "--algos", "rpo_full", "--num_envs", "16", "--iterations", "1", "--device", "cpu",
                "--out", str(out)])
    (row,) = json.loads(out.read_text())["rows"]
    parts = ("env_step", "inference", "storage", "returns", "minibatch", "forward_backward", "optimizer", "logging")
    assert all(row[f"{p}_ms"] >= 0 for p in parts) and row["env_step_ms"] > 0 and row["forward_backward_ms"] > 0
    assert abs(sum(row[f"{p}_ms"] for p in parts) - row["total_ms"]) < 1e-6 * row["total_ms"] + 1e-9
    assert abs(sum(row["share"].values()) - 1) < 1e-9 and res["rows"][0]["num_steps_per_env"] == 16
