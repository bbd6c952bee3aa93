"""The robustness sweeps: scenario values, the CLI's outputs, merging and its errors."""

import json

import pytest

from rl.cli import robustness as cli
from rl.robustness import SWEEPS, sweep_value
from tasks import expand_scenarios


def test_sweep_scenarios_and_values():
    assert expand_scenarios("robustness") == [s for k in ("wind", "mass", "latency", "flicker") for s in SWEEPS[k][0]]
    assert [sweep_value("wind", s) for s in SWEEPS["wind"][0]] == [0, 2, 4, 6, 8, 10]
    assert [sweep_value("mass", s) for s in SWEEPS["mass"][0]] == [-40, -30, -20, -10, 0, 10, 20, 30, 40]
    assert [sweep_value("latency", s) for s in SWEEPS["latency"][0]] == [0, 20, 40, 60, 80, 100, 120]
    assert [sweep_value("flicker", s) for s in SWEEPS["flicker"][0]] == [0, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7]


@pytest.mark.slow
def test_cli_writes_tables_and_curves_and_merges(tmp_path, capsys):
    short = ["--trials", "3", "--device", "cpu", "--sweeps", "mass", "--env", "episode_length_s=0.3"]
    a = cli.main(["--lee_ekf", "gated", "--out", str(tmp_path / "a")] + short)
    b = cli.main(["--policy", "rpo_full=checkpoints/rpo_full_mdp.pt", "--out", str(tmp_path / "b")] + short)
    for r, label in ((a, "lee_ekf_gated"), (b, "rpo_full")):
        pts = r["sweeps"]["mass"][label]
        assert [p["x"] for p in pts] == [-40, -30, -20, -10, 0, 10, 20, 30, 40]
        assert all(0.0 <= p["success_rate"] <= 1.0 and 0.0 <= p["safe_landing_rate"] <= p["success_rate"]
                   for p in pts)
    m = cli.main(["--merge", str(tmp_path / "a" / "robustness.json"), str(tmp_path / "b" / "robustness.json"),
                  "--out", str(tmp_path / "m")])
    assert set(m["sweeps"]["mass"]) == {"lee_ekf_gated", "rpo_full"}
    assert m["device"] == "cpu" and {c["device"] for c in m["controllers"].values()} == {"cpu"}
    assert json.loads((tmp_path / "m" / "robustness.json").read_text())["sweeps"] == m["sweeps"]
    md = (tmp_path / "m" / "robustness.md").read_text()
    assert "| lee_ekf_gated | rpo_full |" in md and md.count("\n| ") == 10
    assert (tmp_path / "m" / "robustness.png").stat().st_size > 10_000


def test_merge_keeps_each_controllers_device():
    from rl.robustness import merge

    def run(label, device):
        return {"trials": 100, "seed": 1, "device": device, "env_overrides": {},
                "controllers": {label: {"controller": "policy", "checkpoint": f"{label}.pt", "device": device}},
                "sweeps": {"wind": {label: [{"x": 0}]}}}

    m = merge([run("a", "cpu"), run("b", "cuda:0")])
    assert m["device"] == "mixed" and m["controllers"]["a"]["device"] == "cpu"
    assert m["controllers"]["b"]["device"] == "cuda:0" and set(m["sweeps"]["wind"]) == {"a", "b"}
    old = run("c", "cpu")
    del old["controllers"]["c"]["device"]  # a file written before controllers carried their device
    assert merge([old])["controllers"]["c"]["device"] == "cpu"
    with pytest.raises(ValueError, match="same trials, seed"):
        merge([run("a", "cpu"), {**run("b", "cpu"), "seed": 2}])


@pytest.mark.parametrize("argv, option", [
    (["--out", "x"], "--policy"),
    (["--policy", "nolabel", "--out", "x"], "--policy"),
    (["--policy", "a=missing.pt", "--out", "x"], "--policy"),
    (["--lee_ekf", "smart", "--out", "x"], "--lee_ekf"),
    (["--lee_ekf", "gated", "--sweeps", "rain", "--out", "x"], "--sweeps"),
    (["--lee_ekf", "gated", "--trials", "0", "--out", "x"], "--trials"),
    (["--lee_ekf", "gated", "--env", "wind.speed=[1,2]", "--out", "x"], "--env"),
    (["--lee_ekf", "gated", "--env", "spawn_radius=-1", "--out", "x"], "--env"),
    (["--merge", "missing.json", "--out", "x"], "--merge"),
])
def test_cli_errors_name_the_option(argv, option, capsys):
    with pytest.raises(SystemExit) as e:
        cli.main(argv)
    assert e.value.code == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and option in err, err
