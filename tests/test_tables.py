"""Results-table assembly from play.json fixture files."""

import json
import os

import pytest

from rl.cli.tables import main
from rl.tables import REFERENCE_TABLE2, TABLE2_ROWS


def _play(path, rows):
    path.write_text(json.dumps({"scenarios": {k: {"trials": 100, "successes": v} for k, v in rows.items()}}))
    return str(path)


def test_table2_and_ablation_from_fixture_files(tmp_path):
    a = _play(tmp_path / "a.json", {"mdp": 99, "flicker_0.3": 97})
    b = _play(tmp_path / "b.json", {"flicker_0.3": 98, "noise_0.25": 96})  # a later file wins
    lee = _play(tmp_path / "lee.json", {s: 50 for s in TABLE2_ROWS})
    out = main(["--rpo_full", a, b, "--lee_ekf", lee, "--rpo", b, "--out", str(tmp_path / "t")])
    rows = {r["scenario"]: r for r in out["table2"]["rows"]}
    assert [r["scenario"] for r in out["table2"]["rows"]] == list(TABLE2_ROWS)
    assert rows["mdp"]["rpo_full"] == "99/100" and rows["flicker_0.3"]["rpo_full"] == "98/100"
    assert rows["flicker_0.5"]["rpo_full"] == "-" and rows["flicker_0.5"]["lee_ekf"] == "50/100"
    assert rows["flicker_0.5"]["ref RPO-LSTM"] == REFERENCE_TABLE2["flicker_0.5"][1] == 92
    abl = {r["scenario"]: r for r in out["ablation"]["rows"]}
    assert abl["noise_0.25"]["rpo"] == "96/100" and abl["noise_0.25"]["ref Full"] == 98
    md = (tmp_path / "t" / "table2.md").read_text()
    assert md.startswith("| scenario | ppo | rpo_full |") and "| mdp | - | 99/100 |" in md
    assert (tmp_path / "t" / "ablation.csv").read_text().splitlines()[0].startswith("scenario,ppo,rpo")


def test_summaries_tag_each_learned_cell_with_its_budget(tmp_path, capsys):
    runs = tmp_path / "runs"
    runs.mkdir()
    for scen, device, envs, its, init in (("mdp", "cuda:0", 4096, 500, None),
                                          ("flicker_0.3", "cpu", 1024, 150, "checkpoints/rpo_full_mdp.pt"),
                                          ("flicker_0.5", "cpu", 4096, 500, "checkpoints/rpo_full_flicker_0.4.pt"),
                                          ("noise_0.25", "cuda:0", 4096, 500, "/tmp/q/rpo_full_mdp/model_499.pt")):
        (runs / f"rpo_full_{scen}_summary.json").write_text(json.dumps(
            {"algo": "rpo_full", "scenario": scen, "device": device, "num_envs": envs, "iterations": its,
             "init_from": init}))
    a = _play(tmp_path / "a.json", {"mdp": 99, "flicker_0.3": 92, "noise_0.2": 90, "flicker_0.5": 98,
                                    "noise_0.25": 97})
    lee = _play(tmp_path / "lee.json", {"mdp": 100})
    out = main(["--rpo_full", a, "--lee_ekf", lee, "--summaries", str(runs), "--out", str(tmp_path / "t")])
    rows = {r["scenario"]: r for r in out["table2"]["rows"]}
    assert rows["mdp"]["rpo_full"] == "99/100 [GPU 4096x500]"
    assert rows["flicker_0.3"]["rpo_full"] == "92/100 [CPU 1024x150]"
    assert rows["noise_0.2"]["rpo_full"] == "90/100"  # no summary: no tag
    assert rows["flicker_0.5"]["rpo_full"] == "98/100 [CPU 4096x500, from flicker_0.4]"  # a curriculum
    assert rows["noise_0.25"]["rpo_full"] == "97/100 [GPU 4096x500]"  # a log-dir start is not a row's policy
    assert rows["mdp"]["lee_ekf"] == "100/100" and rows["flicker_0.4"]["rpo_full"] == "-"
    (runs / "bad_summary.json").write_text("{}")
    with pytest.raises(SystemExit):
        main(["--rpo_full", a, "--summaries", str(runs), "--out", str(tmp_path / "t")])
    assert "bad_summary.json: not a train summary.json" in capsys.readouterr().err


def test_only_another_row_of_the_same_algo_counts_as_a_curriculum_start():
    from rl.tables import curriculum_start

    def start(algo, init, scen="flicker_0.5"):
        return curriculum_start({"algo": algo, "scenario": scen, "init_from": init})

    assert start("rpo_full", "checkpoints/rpo_full_flicker_0.1_noise_0.25.pt") == "flicker_0.1_noise_0.25"
    assert start("rpo", "checkpoints/rpo_full_flicker_0.4.pt") is None  # prefix "rpo_", not an rpo row
    assert start("rpo_full", "checkpoints/rpo_full_mdp.pt") is None
    assert start("rpo_full", "checkpoints/rpo_full_flicker_0.5.pt") is None  # its own row: a resumed fine-tuning
    assert start("rpo_full", None) is None and start("ppo", "logs/ppo_flicker_0.4/model_10.pt") is None


def _events(log_dir, values):
    from torch.utils.tensorboard import SummaryWriter

    w = SummaryWriter(str(log_dir))
    for it, v in enumerate(values):
        w.add_scalar("Train/mean_reward", v, it)
    w.close()
    (ev,) = log_dir.glob("events.out.tfevents.*")
    return ev


def test_scenario_curves_from_event_files_and_from_their_json(tmp_path):
    from rl.tables import load_curves, split_run_name

    assert split_run_name("rpo_full_flicker_0.3") == ("rpo_full", "flicker_0.3")
    assert split_run_name("rpo_critic_noise_0.25") == ("rpo_critic", "noise_0.25")
    assert split_run_name("rpo_flicker_0.1_noise_0.25") == ("rpo", "flicker_0.1_noise_0.25")
    files = []
    for name, vals in {"rpo_full_flicker_0.3": [1.0, 2.0, 3.0], "ppo_flicker_0.3": [1.0, 1.5],
                       "rpo_full_noise_0.2": [4.0]}.items():
        ev = _events(tmp_path / "logs" / name, vals)
        files.append(str(ev.rename(tmp_path / f"{name}.tfevents")))
    files.append(str(_events(tmp_path / "logs" / "ppo_noise_0.2", [2.0])))  # rsl_rl's own file name
    out = main(["--scenario_curves", *files, "--out", str(tmp_path / "t")])
    curves = json.loads((tmp_path / "t" / "curves.json").read_text())
    assert curves["rpo_full_flicker_0.3"]["Train/mean_reward"] == [[0, 1.0], [1, 2.0], [2, 3.0]]
    assert set(curves) == {"rpo_full_flicker_0.3", "ppo_flicker_0.3", "rpo_full_noise_0.2", "ppo_noise_0.2"}
    assert os.path.getsize(out["scenario_curves"]) > 10_000
    again = main(["--scenario_curves", str(tmp_path / "t" / "curves.json"), "--out", str(tmp_path / "t2")])
    assert load_curves([str(tmp_path / "t2" / "curves.json")]) == curves and os.path.isfile(again["scenario_curves"])


ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def test_the_manifest_lists_every_checkpoint_with_its_hash_and_reproduces_the_tables_tags():
    """checkpoints/MANIFEST.json: one entry per committed checkpoint, the right sha256 and test count, and budget tags
    that are exactly the ones of the published tables."""
    import hashlib

    from rl.tables import load_manifest, manifest_budgets, table_column

    manifest = load_manifest(os.path.join(ROOT, "checkpoints", "MANIFEST.json"))
    files = sorted(f for f in os.listdir(os.path.join(ROOT, "checkpoints")) if f.endswith(".pt"))
    assert sorted(e["file"] for e in manifest["checkpoints"].values()) == files
    cells = {}
    for name in ("table2", "ablation"):
        table = json.load(open(os.path.join(ROOT, "docs", "tables", "tables.json")))[name]
        for row in table["rows"]:
            for col in table["columns"]:
                cell = row.get(col)
                if isinstance(cell, str) and "[" in cell:
                    cells[(col, row["scenario"])] = cell
    budgets = manifest_budgets(manifest)
    robust = 0
    for name, e in manifest["checkpoints"].items():
        data = open(os.path.join(ROOT, "checkpoints", e["file"]), "rb").read()
        assert hashlib.sha256(data).hexdigest() == e["sha256"], name
        if e["scenario"] == "robust":  # one policy, every Table-2 row: the test counts per row
            robust += 1
            for r in TABLE2_ROWS:
                key = (table_column(e["algo"], e["scenario"]), r)
                assert cells[key] == f"{e['test']['successes'][r]}/{e['test']['trials']} [{budgets[key]}]", name
            continue
        key = (e["algo"], e["scenario"])
        if key in cells:
            assert cells[key] == f"{e['test']['successes']}/{e['test']['trials']} [{budgets[key]}]", name
    # 20 learned Table-2 cells + 15 ablation cells, 6 of them (ppo, rpo_full) in both; 10 per robust policy
    assert len(cells) == 29 + 10 * robust


def test_tables_from_a_manifest_evaluate_each_checkpoint(tmp_path):
    import shutil

    from rl.cli.tables import evaluate_manifest

    shutil.copy(os.path.join(ROOT, "checkpoints", "rpo_mdp.pt"), tmp_path / "rpo_mdp.pt")
    (tmp_path / "m.json").write_text(json.dumps({"format": "uav-warp/manifest/1", "checkpoints": {"rpo_mdp": {
        "file": "rpo_mdp.pt", "algo": "rpo", "scenario": "mdp", "device": "cpu", "num_envs": 64, "iterations": 2}}}))
    results = evaluate_manifest(str(tmp_path / "m.json"), trials=2, seed=1, device="cpu", out=str(tmp_path / "t"),
                                lee_ekf=False, log=lambda m: None)
    entry = json.load(open(tmp_path / "t" / "play" / "rpo_mdp" / "play.json"))
    assert results["rpo"]["mdp"] == entry["scenarios"]["mdp"] and entry["scenarios"]["mdp"]["trials"] == 2
    assert entry["checkpoint"].endswith("rpo_mdp.pt")


def test_the_robust_policy_fills_every_table2_row_and_entries_reevaluate_one_checkpoint(tmp_path):
    """A manifest entry trained on ``robust`` is one policy flown on every Table-2 row, in its own
    ``rpo_full_robust`` column with its budget tag on each row; ``--entries`` evaluates only the named entry and
    reads the others from the earlier run's play.json, refusing one of other trials or seed by file name."""
    import shutil

    from rl.cli.tables import evaluate_manifest, manifest_jobs
    from rl.tables import TABLE2_ROWS, manifest_budgets

    shutil.copy(os.path.join(ROOT, "checkpoints", "rpo_mdp.pt"), tmp_path / "rpo_mdp.pt")
    budget = {"device": "cpu", "num_envs": 64, "iterations": 2}
    manifest = {"format": "uav-warp/manifest/1", "checkpoints": {
        "rpo_mdp": {"file": "rpo_mdp.pt", "algo": "rpo", "scenario": "mdp", **budget},
        "rpo_full_robust": {"file": "rpo_full_robust.pt", "algo": "rpo_full", "scenario": "robust", **budget},
        "rpo_full_allweather": {"file": "rpo_full_allweather.pt", "algo": "rpo_full",
                                "scenario": "robust_dr_wind_0-8_latency_0-80ms", **budget}}}
    (tmp_path / "m.json").write_text(json.dumps(manifest))
    jobs = {j[0]: j for j in manifest_jobs(manifest, str(tmp_path), lee_ekf=False)}
    assert "rpo_full_allweather" not in jobs  # no table row: its figures live in its recipe's docs
    del manifest["checkpoints"]["rpo_full_allweather"]
    assert jobs["rpo_full_robust"][3:] == (list(TABLE2_ROWS), "rpo_full_robust")
    assert jobs["rpo_mdp"][3:] == (["mdp"], "rpo")
    tags = manifest_budgets(manifest)
    assert all(tags[("rpo_full_robust", r)] == "CPU 64x2" for r in TABLE2_ROWS) and ("rpo_full", "robust") not in tags

    out = tmp_path / "t"
    earlier = out / "play" / "rpo_full_robust" / "play.json"
    earlier.parent.mkdir(parents=True)
    cells = {r: {"trials": 2, "successes": i % 3, "safe_landings": 0} for i, r in enumerate(TABLE2_ROWS)}
    earlier.write_text(json.dumps({"trials": 2, "seed": 1, "scenarios": cells}))
    results = evaluate_manifest(str(tmp_path / "m.json"), trials=2, seed=1, device="cpu", out=str(out),
                                lee_ekf=False, entries=["rpo_mdp"], log=lambda m: None)
    assert results["rpo_full_robust"] == cells and results["rpo"]["mdp"]["trials"] == 2
    assert (out / "play" / "rpo_mdp" / "play.json").is_file()
    with pytest.raises(ValueError, match="'rpo_nope' is not in the manifest"):
        evaluate_manifest(str(tmp_path / "m.json"), 2, 1, "cpu", str(out), lee_ekf=False, entries=["rpo_nope"])
    with pytest.raises(ValueError, match=r"evaluation of rpo_full_robust holds 2 trials at seed 1 .* not 2 at seed 2"):
        evaluate_manifest(str(tmp_path / "m.json"), 2, 2, "cpu", str(out), lee_ekf=False, entries=["rpo_mdp"])
    # every cell is collected in <out>/plays.json, which stands in for the per-entry folders of a fresh checkout
    plays = json.loads((out / "plays.json").read_text())
    assert plays["format"] == "uav-warp/plays/1" and set(plays["plays"]) == {"rpo_mdp", "rpo_full_robust"}
    assert plays["plays"]["rpo_mdp"] == json.loads((out / "play" / "rpo_mdp" / "play.json").read_text())
    shutil.copy(earlier, tmp_path / "earlier.json")
    shutil.copy(out / "play" / "rpo_mdp" / "play.json", tmp_path / "rpo_mdp.json")
    shutil.rmtree(out / "play" / "rpo_full_robust")
    again = evaluate_manifest(str(tmp_path / "m.json"), trials=2, seed=1, device="cpu", out=str(out),
                              lee_ekf=False, entries=["rpo_mdp"], log=lambda m: None)
    assert again["rpo_full_robust"] == cells
    shutil.rmtree(out / "play")
    (out / "plays.json").unlink()
    with pytest.raises(ValueError, match="no earlier evaluation of rpo_full_robust"):
        evaluate_manifest(str(tmp_path / "m.json"), 2, 1, "cpu", str(out), lee_ekf=False, entries=["rpo_mdp"])
    earlier, mdp = tmp_path / "earlier.json", tmp_path / "rpo_mdp.json"

    table = main(["--rpo_full", str(mdp), "--rpo_full_robust", str(earlier),
                  "--out", str(tmp_path / "tab")])["table2"]
    cols = table["columns"]
    assert cols.index("rpo_full") < cols.index("rpo_full_robust") < cols.index("lee_ekf")
    assert "rpo_full_robust safe" in cols and "ppo_robust" not in cols
    assert [row["rpo_full_robust"] for row in table["rows"]] == [f"{i % 3}/2" for i in range(len(TABLE2_ROWS))]
    plain = main(["--rpo_full", str(mdp), "--out", str(tmp_path / "tab2")])
    assert not any(c.endswith("_robust") for c in plain["table2"]["columns"])


def test_safe_landings_follow_the_paper_metric_columns(tmp_path):
    p = tmp_path / "a.json"
    p.write_text(json.dumps({"scenarios": {"mdp": {"trials": 100, "successes": 99, "safe_landings": 71}}}))
    out = main(["--rpo_full", str(p), "--out", str(tmp_path / "t")])
    cols = out["table2"]["columns"]
    assert cols.index("rpo_full") < cols.index("rpo_full safe") < cols.index("ref PPO")
    row = out["table2"]["rows"][0]
    assert row["rpo_full"] == "99/100" and row["rpo_full safe"] == "71/100" and row["ppo safe"] == "-"
