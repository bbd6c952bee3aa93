"""Results-table assembly from play.json fixture files."""

import json

from tools.tables import REFERENCE_TABLE2, TABLE2_ROWS, main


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
