"""Quiet console output (rl.console): one line per training iteration, no Warp banner or module loads, no rsl_rl
model printouts unless ``--verbose``; a default 2-trial play prints at most 15 lines."""

import os
import subprocess
import sys

import pytest

from rl.cli import train
from rl.console import progress_line

from helpers import PAPER_RUN

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
TINY = [*PAPER_RUN, "--num_envs", "8", "--max_iterations", "2", "--episode_length_s", "0.2", "--device", "cpu"]


def test_progress_line_formats_every_field():
    line = progress_line(120, 1000, 0.8251, None, 1432.46, 0.4849, 65536.4, 372.9)
    assert line == ("[train] 120/1000  landed 0.83  safe -  reward 1432.5  std 0.48  65,536 steps/s  ETA 0:06:12")
    assert "reward -" in progress_line(0, 2, None, None, None, 0.5, 10.0, float("nan"))


@pytest.mark.slow
def test_training_prints_one_line_per_iteration_unless_verbose(tmp_path, capsys):
    assert train.main([*TINY, "--log_dir", str(tmp_path / "quiet")]) == 0
    out = capsys.readouterr().out
    lines = [ln for ln in out.splitlines() if ln.startswith("[train] ") and "/2 " in ln]
    assert [ln.split()[1] for ln in lines] == ["0/2", "1/2"], out
    for noise in ("Learning iteration", "Actor Model", "Resolved observation sets", "Could not find git", "Module "):
        assert noise not in out, noise
    assert train.main([*TINY, "--log_dir", str(tmp_path / "verbose"), "--verbose"]) == 0
    out = capsys.readouterr().out
    assert "Learning iteration" in out and "Actor Model" in out


@pytest.mark.slow
def test_a_default_two_trial_play_prints_at_most_15_lines(tmp_path):
    cmd = [sys.executable, os.path.join(ROOT, "tools", "play.py"), "--checkpoint",
           os.path.join(ROOT, "checkpoints", "rpo_full_robust.pt"), "--trials", "2", "--device", "cpu",
           "--episode_length_s", "1", "--out", str(tmp_path / "play")]
    done = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr[-2000:]
    lines = (done.stdout + done.stderr).splitlines()
    assert len(lines) <= 15, "\n".join(lines)
    assert not any(ln.startswith("Module ") or ln.startswith("Warp 1.") for ln in lines), "\n".join(lines)


def test_play_writes_an_animation_of_the_first_trials(tmp_path):
    from PIL import Image

    from rl.cli import play

    gif = tmp_path / "landings.gif"
    result = play.main(["--checkpoint", os.path.join(ROOT, "checkpoints", "rpo_full_robust.pt"), "--trials", "3",
                        "--video", str(gif), "--video_trials", "2", "--episode_length_s", "1.0", "--device", "cpu",
                        "--out", str(tmp_path / "play"), "--quiet"])
    assert result["scenarios"]["mdp"]["trials"] == 3
    with Image.open(gif) as im:
        assert im.n_frames >= 10  # 1 s at 10 frames per second, played in real time
        assert im.size[0] > im.size[1] > 200  # two columns (trials) of top-down and side views
