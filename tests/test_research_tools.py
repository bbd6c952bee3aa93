"""The research harnesses of tools/research/ (not installed): the seed-spread table (``spread.py``), the
learning-curve comparison of two groups of runs (``curve_compare.py``) on event files written here, the
mean-against-sampled-actions probe (``action_noise.py``) and the teacher on static buffers (``teacher_graph.py``)."""

from __future__ import annotations

import json
import math
import os
import sys

import pytest

sys.path.insert(0, os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "tools", "research"))
import action_noise  # noqa: E402
import curve_compare  # noqa: E402
import spread  # noqa: E402
import teacher_graph  # noqa: E402


def _run(tmp_path, name: str, offset: float, n: int = 100):
    from torch.utils.tensorboard import SummaryWriter

    d = tmp_path / name
    w = SummaryWriter(str(d))
    for it in range(n):
        w.add_scalar("Train/mean_reward", it + offset, it)
        w.add_scalar("Landing/success_rate", min(1.0, it / 100 + offset / 100), it)
    w.close()
    return str(d)


def test_points_inside_the_reference_spread_count_and_windows_average(tmp_path):
    a = [_run(tmp_path, f"a{i}", o) for i, o in enumerate((-2.0, 0.0, 2.0))]
    b_in = [_run(tmp_path, f"b{i}", o) for i, o in enumerate((-1.0, 0.0, 1.5))]
    b_out = [_run(tmp_path, f"c{i}", o) for i, o in enumerate((5.0, 6.0, 7.0))]
    text = curve_compare.main(["--a", *a, "--b", *b_in, "--every", "25", "--window", "5",
                               "--names", "base", "bf16", "--out", str(tmp_path / "c.md")])
    assert "bf16's mean against base's min-max at 4 points: 4 inside, 0 above, 0 below" in text
    assert (tmp_path / "c.md").read_text() == text
    # iteration 24 averages iterations 20..24 (mean 22) plus each run's offset
    assert "| 24 | 22 [20, 24] | 22.2 [21, 23.5] | inside |" in text
    runs = [{p: curve_compare.read_scalars(curve_compare.event_file(p)) for p in g} for g in (a, b_out)]
    res = curve_compare.compare(*runs, every=25, window=5)
    assert res["Train/mean_reward"]["above"] == 4 and res["Train/mean_reward"]["points"] == 4
    res = curve_compare.compare(runs[1], runs[0], every=25, window=5)
    assert res["Train/mean_reward"]["below"] == 4 and res["Train/mean_reward"]["inside"] == 0


def test_only_iterations_every_run_reached_are_compared(tmp_path):
    a = [_run(tmp_path, "a", 0.0, n=100)]
    b = [_run(tmp_path, "b", 0.0, n=60)]
    runs = [{p: curve_compare.read_scalars(curve_compare.event_file(p)) for p in g} for g in (a, b)]
    res = curve_compare.compare(*runs, every=25, window=5)
    assert [r["iteration"] for r in res["Landing/success_rate"]["rows"]] == [24, 49]


def test_bad_inputs_name_the_option(tmp_path, capsys):
    a = _run(tmp_path, "a", 0.0)
    with pytest.raises(SystemExit):
        curve_compare.main(["--a", a, "--b", a, "--every", "0"])
    assert "--every" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        curve_compare.main(["--a", a, "--b", str(tmp_path / "nothing")])
    assert "no events.out.tfevents" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        curve_compare.main(["--a", a, "--b", a, "--tags", "Train/nope"])
    assert "Train/nope" in capsys.readouterr().err


def test_seed_spread_table(tmp_path):
    files = []
    for i, (ok, safe) in enumerate(((98, 90), (100, 96), (95, 97))):
        f = tmp_path / f"p{i}.json"
        f.write_text(json.dumps({"trials": 100, "scenarios": {"mdp": {"successes": ok, "safe_landings": safe},
                                                              "noise_0.2": {"successes": 90 + i, "safe_landings": i}}}))
        files.append(str(f))
    t = spread.spread([json.loads(open(f).read()) for f in files])
    assert t["mdp"] == {"successes": [98, 100, 95], "safe_landings": [90, 96, 97]}
    md = spread.main(files + ["--out", str(tmp_path / "s.md")])
    assert "| mdp | 95 / 98 / 100 | 90 / 96 / 97 |" in md and "| noise_0.2 | 90 / 91 / 92 | 0 / 1 / 2 |" in md
    assert (tmp_path / "s.md").read_text() == md


def test_expected_clipped_action_matches_monte_carlo():
    import torch

    mu = torch.tensor([-1.0, -0.6, 0.0, 0.3, 0.95, 1.0])
    std = torch.tensor([0.05, 1.1, 0.5, 2.0, 0.64, 1.0])
    g = torch.Generator().manual_seed(0)
    eps = torch.randn(400_000, mu.numel(), generator=g, dtype=torch.float64)
    mc = (mu.double() + std.double() * eps).clamp(-1.0, 1.0).mean(0)
    assert torch.allclose(action_noise.expected_clipped(mu, std).double(), mc, atol=5e-3)
    # a narrow Gaussian inside the limits keeps its mean; one centred on a limit: 1 + std * E[min(eps, 0)]
    assert abs(action_noise.expected_clipped(torch.tensor(0.2), torch.tensor(1e-3)).item() - 0.2) < 1e-6
    assert abs(action_noise.expected_clipped(torch.tensor(1.0), torch.tensor(0.5)).item()
               - (1.0 - 0.5 / math.sqrt(2.0 * math.pi))) < 1e-5


@pytest.mark.slow
def test_action_noise_mean_mode_flies_as_uav_warp_play(tmp_path):
    """The probe's ``mean`` mode is the controller uav-warp-play evaluates: the same landings on the same trials."""
    from rl.evaluate import evaluate

    ckpt = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "checkpoints", "rpo_full_mdp.pt")
    res = action_noise.main(["--checkpoint", ckpt, "--trials", "6", "--seed", "3", "--episode_length_s", "8",
                             "--out", str(tmp_path / "n.json")])
    play = evaluate(ckpt, ["mdp"], trials=6, seed=3, device="cpu", log=lambda m: None,
                    env_overrides={"episode_length_s": 8.0})["scenarios"]["mdp"]
    assert res["modes"]["mean"]["landed"] == play["successes"] > 0  # landings within the 8 s time-out
    assert res["modes"]["mean"]["safe"] == play["safe_landings"]
    assert json.loads((tmp_path / "n.json").read_text())["modes"].keys() == set(action_noise.MODES)
    for r in res["modes"].values():
        assert 0.0 <= r["mean_beyond_0.9"] <= 1.0 and r["mean_gap_to_clipped_mean"] >= 0.0 and r["std"] > 0.0


def test_the_teacher_graph_probe_reports_equal_actions_and_both_times():
    """The probe (rl.teacher_graph.GraphedTeacher against the eager teacher on the same inputs) on the CPU, where
    both run eagerly: no difference, every slot bound, no CUDA graph, both timed."""
    result = teacher_graph.compare(num_envs=8, steps=30, warmup=2, device="cpu",
                                   env_overrides={"episode_length_s": 0.3})
    assert result["max_abs_action_diff"] == 0.0 and result["episodes_ended"] >= 8
    assert result["slots"] >= 30 and result["slots_bound"] and result["cuda_graphs"] == 0
    assert result["eager_s_per_step"] > 0 and result["graphed_s_per_step"] > 0
