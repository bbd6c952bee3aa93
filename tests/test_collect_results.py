"""tools/collect_results.py: queue archives land where evaluate_checkpoints.sh and tables.py read them."""

import json
import tarfile

import pytest

from tools import collect_results


def _archive(tmp_path, name, files):
    src = tmp_path / f"src_{name}"
    src.mkdir()
    for fname, text in files.items():
        (src / fname).write_text(text)
    path = tmp_path / f"{name}.tar.gz"
    with tarfile.open(path, "w:gz") as tar:
        for fname in files:
            tar.add(src / fname, arcname=fname)
    return str(path)


def _summary(stem):
    log = f"/tmp/uav_queue/logs/{stem}"
    return json.dumps({"algo": stem.split("_")[0], "log_dir": log, "checkpoint": f"{log}/model_499.pt",
                       "small_checkpoint": f"{log}/policy_small.pt", "iterations": 500})


def test_members_go_to_the_repository_layout(tmp_path):
    root, events, other = tmp_path / "repo", tmp_path / "events", tmp_path / "other"
    first = _archive(tmp_path, "call1", {"rpo_lstm_mdp.pt": "old",
                                         "rpo_lstm_mdp_summary.json": _summary("rpo_lstm_mdp"), "select.json": "{}"})
    second = _archive(tmp_path, "call2", {"rpo_lstm_mdp.pt": "new", "rpo_flicker_0.3.tfevents": "ev",
                                          "rpo_flicker_0.3_summary.json": _summary("rpo_flicker_0.3"),
                                          "rpo_full_mdp_g995.pt": "variant", "rpo_flicker_0.3_pick.json": "{}",
                                          "rpo_full_mdp_s2_pick.json": "{}"})
    placed = dict(collect_results.collect([first, second], root, events, other))
    assert (root / "checkpoints" / "rpo_lstm_mdp.pt").read_text() == "new"  # the later archive wins
    assert placed["rpo_flicker_0.3.tfevents"] == events / "rpo_flicker_0.3.tfevents"
    assert placed["select.json"] == other / "select.json"
    assert placed["rpo_flicker_0.3_pick.json"] == root / "docs" / "runs" / "finetune" / "rpo_flicker_0.3_pick.json"
    assert placed["rpo_full_mdp_g995.pt"] == other / "rpo_full_mdp_g995.pt"  # a candidate, not a table row
    assert placed["rpo_full_mdp_s2_pick.json"] == other / "rpo_full_mdp_s2_pick.json"
    mdp = json.loads((root / "docs" / "runs" / "rpo_lstm_mdp_summary.json").read_text())
    assert mdp["log_dir"] == "<log_root>/rpo_lstm_mdp" and mdp["checkpoint"] == "<log_root>/rpo_lstm_mdp/model_499.pt"
    ft = json.loads((root / "docs" / "runs" / "finetune" / "rpo_flicker_0.3_summary.json").read_text())
    assert ft["small_checkpoint"] == "<log_root>/rpo_flicker_0.3/policy_small.pt" and ft["iterations"] == 500


def test_a_run_that_lost_to_its_incumbent_leaves_the_row_as_committed(tmp_path):
    """run_queue --incumbents: a pick that kept the committed checkpoint sends the whole run to --other."""
    root, events, other = tmp_path / "repo", tmp_path / "events", tmp_path / "other"
    (root / "checkpoints").mkdir(parents=True)
    (root / "checkpoints" / "rpo_full_noise_0.2.pt").write_text("committed")
    lost = {"chosen": "incumbent", "incumbent": {"checkpoint": "checkpoints/rpo_full_noise_0.2.pt", "successes": 9}}
    won = {"chosen": "run", "incumbent": {"checkpoint": "checkpoints/rpo_full_flicker_0.5.pt", "successes": 7}}
    archive = _archive(tmp_path, "call", {
        "rpo_full_noise_0.2.pt": "copy", "rpo_full_noise_0.2_pick.json": json.dumps(lost),
        "rpo_full_noise_0.2_summary.json": _summary("rpo_full_noise_0.2"), "rpo_full_noise_0.2.tfevents": "ev",
        "rpo_full_flicker_0.5.pt": "new", "rpo_full_flicker_0.5_pick.json": json.dumps(won)})
    placed = dict(collect_results.collect([archive], root, events, other))
    assert (root / "checkpoints" / "rpo_full_noise_0.2.pt").read_text() == "committed"
    assert all(placed[f"rpo_full_noise_0.2{k}"] == other / f"rpo_full_noise_0.2{k}"
               for k in (".pt", "_pick.json", "_summary.json", ".tfevents"))
    assert (root / "checkpoints" / "rpo_full_flicker_0.5.pt").read_text() == "new"
    finetune = root / "docs" / "runs" / "finetune"
    assert placed["rpo_full_flicker_0.5_pick.json"] == finetune / "rpo_full_flicker_0.5_pick.json"


def test_rejects_a_missing_archive(tmp_path, capsys):
    with pytest.raises(SystemExit):
        collect_results.main([str(tmp_path / "nope.tar.gz")])
    assert "archives: no such file" in capsys.readouterr().err
