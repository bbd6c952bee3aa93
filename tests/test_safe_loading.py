"""Checkpoints load with ``torch.load(weights_only=True)``: a crafted ``.pt`` whose pickle would run a command is
refused with one line at every entry point, and the command never runs; real full and small checkpoints (numpy
arrays in the exact-resume state included) still load."""

import os

import pytest
import torch

from rl import evaluate as rl_evaluate
from rl.checkpoint import CheckpointError, read_checkpoint_file
from rl.cli import export_policy, pick_checkpoint, play, train

from helpers import PAPER_RUN

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


class _RunsCode:
    """Unpickling this calls ``os.system`` (what a malicious checkpoint does)."""

    def __init__(self, marker):
        self.marker = marker

    def __reduce__(self):
        return (os.system, (f"touch {self.marker}",))


@pytest.fixture()
def evil(tmp_path):
    marker = tmp_path / "ran"
    path = tmp_path / "evil.pt"
    torch.save({"actor_state_dict": _RunsCode(marker), "iter": 3, "optimizer_state_dict": {}}, path)
    run = tmp_path / "run"  # a run folder whose latest checkpoint is the crafted file
    run.mkdir()
    torch.save({"actor_state_dict": _RunsCode(marker), "iter": 3, "optimizer_state_dict": {}}, run / "model_3.pt")
    return path, run, marker


ENTRY_POINTS = {
    "play --checkpoint": lambda f, run: play.main(["--checkpoint", f, "--device", "cpu", "--trials", "1"]),
    "play --checkpoint DIR": lambda f, run: play.main(["--checkpoint", run, "--device", "cpu", "--trials", "1"]),
    "export --checkpoint": lambda f, run: export_policy.main(["--checkpoint", f, "--out", run + "_x"]),
    "train --init_from": lambda f, run: train.main([*PAPER_RUN, "--init_from", f, "--device", "cpu",
                                                    "--print_config"]),
    "train --resume": lambda f, run: train.main([*PAPER_RUN, "--resume", f, "--device", "cpu", "--print_config"]),
    "train --resume DIR": lambda f, run: train.main([*PAPER_RUN, "--resume", run, "--device", "cpu",
                                                     "--print_config"]),
    "pick --incumbent": lambda f, run: pick_checkpoint.main(["--log_dir", run, "--scenario", "mdp", "--incumbent", f,
                                                             "--device", "cpu"]),
}


@pytest.mark.parametrize("entry", list(ENTRY_POINTS))
def test_a_code_running_checkpoint_is_refused_at_every_entry_point(entry, evil, capsys):
    path, run, marker = evil
    with pytest.raises(SystemExit) as exc:
        ENTRY_POINTS[entry](str(path), str(run))
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "refused" in err[0] and "system" in err[0], err
    assert not marker.exists(), f"{entry} ran the checkpoint's command"


def test_evaluate_and_the_loader_refuse_it_too(evil):
    path, run, marker = evil
    with pytest.raises(CheckpointError, match="refused"):
        rl_evaluate.evaluate(str(path), ["mdp"], trials=1, seed=1, device="cpu")
    with pytest.raises(CheckpointError, match="refused"):
        read_checkpoint_file(str(path))
    assert not marker.exists()


def test_real_checkpoints_load_without_unsafe_globals():
    for name in ("rpo_full_robust.pt", "ppo_mdp.pt"):
        raw = read_checkpoint_file(os.path.join(ROOT, "checkpoints", name))
        assert "actor_state_dict" in raw and isinstance(raw["env_cfg"], dict)
