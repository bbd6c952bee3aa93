"""tools/run_queue.py: the job plan, the MDP selection and the deadline logic (no training is run)."""

import json
import sys

import pytest

from tools import run_queue


def _play(path, successes):
    path.write_text(json.dumps({"scenarios": {"mdp": {"trials": 500, "successes": successes}}}))


def _names(args, state):
    return [j.name for j in run_queue.plan(args, state)]


def _cmd(args, state, name):
    (job,) = [j for j in run_queue.plan(args, state) if j.name == name]
    return job.commands[0]


def test_plan_order_and_defaults(tmp_path):
    args = run_queue.parse_args(["--list", "--state", str(tmp_path)])
    names = _names(args, tmp_path)
    assert names[0] == "select"  # no gamma variants by default (gamma 0.995 did worse, docs/results.md)
    gammas = run_queue.parse_args(["--list", "--state", str(tmp_path), "--gammas", "0.995", "0.998"])
    assert _names(gammas, tmp_path)[:4] == ["eval_base", "rpo_full_mdp_g995", "rpo_full_mdp_g998", "select"]
    assert names[-1] == "benchmark"
    assert sum(n.startswith("ft_rpo_full_") for n in names) == 9 and sum(n.startswith("ft_ppo_") for n in names) == 9
    for algo in ("rpo", "rpo_critic", "rpo_lstm"):
        assert f"{algo}_mdp" in names
        assert {f"ft_{algo}_{s}" for s in run_queue.ABLATION_SCENARIOS} <= set(names)
    assert "ppo_mdp" not in names  # committed ppo checkpoint reused while gamma stays 0.99
    cmd = _cmd(args, tmp_path, "ft_rpo_full_flicker_0.5")
    assert cmd[cmd.index("--init_from") + 1] == "checkpoints/rpo_full_mdp.pt"
    assert cmd[cmd.index("--max_iterations") + 1] == "500" and cmd[cmd.index("--num_envs") + 1] == "4096"


def test_select_picks_most_successes_and_propagates_gamma(tmp_path):
    args = run_queue.parse_args(["--list", "--state", str(tmp_path), "--ft_iterations", "40", "--gammas", "0.995",
                                 "0.998"])
    res = tmp_path / "results"
    res.mkdir()
    _play(res / "rpo_full_mdp_base_play.json", 480)
    _play(res / "rpo_full_mdp_g995_play.json", 493)
    _play(res / "rpo_full_mdp_g998_play.json", 490)
    run_queue.select(args, tmp_path)
    sel = json.loads((tmp_path / "select.json").read_text())
    assert sel["gamma"] == 0.995 and sel["successes"] == 493 and sel["checkpoint"].endswith("rpo_full_mdp_g995.pt")
    names = _names(args, tmp_path)
    assert "ppo_mdp" in names and names.index("ppo_mdp") < names.index("ft_ppo_flicker_0.3")
    ft = _cmd(args, tmp_path, "ft_rpo_full_noise_0.2")
    assert ft[ft.index("--init_from") + 1] == sel["checkpoint"] and "algorithm.gamma=0.995" in ft
    ppo = _cmd(args, tmp_path, "ft_ppo_noise_0.2")
    assert ppo[ppo.index("--init_from") + 1].endswith("ppo_mdp/policy_small.pt")


def test_seed_variants_pick_their_best_checkpoint_and_compete_in_the_selection(tmp_path):
    args = run_queue.parse_args(["--list", "--state", str(tmp_path), "--mdp_seeds", "1", "2"])
    assert _names(args, tmp_path)[:4] == ["eval_base", "rpo_full_mdp_s1", "rpo_full_mdp_s2", "select"]
    train, pick = next(j for j in run_queue.plan(args, tmp_path) if j.name == "rpo_full_mdp_s2").commands
    assert train[train.index("--seed") + 1] == "2" and "algorithm.gamma=0.99" in train
    assert pick[pick.index("--min_iteration") + 1] == "300" and pick[pick.index("--every") + 1] == "50"
    assert pick[pick.index("--trials") + 1] == "500" and pick[pick.index("--seed") + 1] == "11"
    res = tmp_path / "results"
    res.mkdir()
    _play(res / "rpo_full_mdp_base_play.json", 460)
    for seed, scores in ((1, {"300": 470, "499": 455}), (2, {"350": 488, "499": 481})):
        best = max(scores, key=scores.get)
        (res / f"rpo_full_mdp_s{seed}_pick.json").write_text(json.dumps({"successes": scores, "iteration": int(best)}))
    run_queue.select(args, tmp_path)
    sel = json.loads((tmp_path / "select.json").read_text())
    assert sel["successes"] == 488 and sel["checkpoint"].endswith("rpo_full_mdp_s2.pt") and sel["gamma"] == 0.99
    names = _names(args, tmp_path)
    assert "ppo_mdp" not in names  # the discount is unchanged: the committed ppo policy stays the baseline
    ft = _cmd(args, tmp_path, "ft_rpo_full_flicker_0.5")
    assert ft[ft.index("--init_from") + 1] == sel["checkpoint"] and ft[ft.index("--seed") + 1] == "0"


def test_select_tie_keeps_committed_checkpoint(tmp_path):
    args = run_queue.parse_args(["--list", "--state", str(tmp_path), "--gammas", "0.995"])
    (tmp_path / "results").mkdir()
    _play(tmp_path / "results" / "rpo_full_mdp_base_play.json", 490)
    _play(tmp_path / "results" / "rpo_full_mdp_g995_play.json", 490)
    run_queue.select(args, tmp_path)
    sel = json.loads((tmp_path / "select.json").read_text())
    assert sel["checkpoint"] == "checkpoints/rpo_full_mdp.pt" and sel["gamma"] == 0.99


def test_deadline_leaves_jobs_for_the_next_call(tmp_path):
    run_queue.main(["--out", str(tmp_path / "out"), "--state", str(tmp_path / "s"), "--deadline", "5",
                    "--gammas", "0.995"])
    log = (tmp_path / "out" / "queue.log").read_text()
    assert "skip: eval_base needs" in log and not list((tmp_path / "s" / "done").iterdir())
    assert not (tmp_path / "out" / "results.tar.gz").exists()


def test_no_gamma_variants_fine_tunes_the_committed_policy(tmp_path):
    args = run_queue.parse_args(["--list", "--state", str(tmp_path), "--gammas"])
    names = _names(args, tmp_path)
    assert names[0] == "select" and "eval_base" not in names
    run_queue.select(args, tmp_path)
    sel = json.loads((tmp_path / "select.json").read_text())
    assert sel["checkpoint"] == "checkpoints/rpo_full_mdp.pt" and sel["gamma"] == 0.99


def test_parallel_jobs_overlap_and_wait_for_what_they_need(tmp_path, monkeypatch):
    stamps = tmp_path / "stamps"
    stamps.mkdir()

    def job(name, after=(), exclusive=False):
        return _stamped_job(stamps, name, after=after, exclusive=exclusive)

    jobs = [job("a"), job("b"), job("c", after=("a",)), job("bench", after=("a",), exclusive=True),
            job("d", after=("c",))]
    monkeypatch.setattr(run_queue, "plan", lambda args, state: jobs)
    monkeypatch.setattr(run_queue, "WARMUP", None)
    (tmp_path / "s").mkdir()
    (tmp_path / "s" / "warm").touch()  # kernels compiled: no compile allowance in the estimates
    run_queue.main(["--out", str(tmp_path / "out"), "--state", str(tmp_path / "s"), "--parallel", "2",
                    "--deadline", "60"])

    def t(name, edge):
        return float((stamps / f"{name}.{edge}").read_text())

    assert t("a", "start") < t("b", "end") and t("b", "start") < t("a", "end")  # a and b ran together
    assert t("c", "start") >= t("a", "end")  # c needs a
    assert t("bench", "start") >= max(t("b", "end"), t("c", "end"))  # exclusive: waits for the running jobs
    assert t("d", "start") >= t("bench", "end") or t("d", "end") <= t("bench", "start")  # and nothing beside it
    assert sorted(f.name for f in (tmp_path / "s" / "done").iterdir()) == ["a", "b", "bench", "c", "d"]
    assert "queue empty" in (tmp_path / "out" / "queue.log").read_text()


def _stamped_job(stamps, name, est_s=1.0, after=(), exclusive=False):
    code = (f"import pathlib, time; p = pathlib.Path({str(stamps)!r}); "
            f"(p / '{name}.start').write_text(repr(time.time())); time.sleep(0.5); "
            f"(p / '{name}.end').write_text(repr(time.time()))")
    return run_queue.Job(name, est_s, [[sys.executable, "-c", code]], after=after, exclusive=exclusive)


@pytest.mark.parametrize("parallel", ["2", "1"])
def test_a_job_that_fits_only_unshared_runs_alone(tmp_path, monkeypatch, parallel):
    """--parallel 2 --parallel_slowdown 3: a 50-s job needs 150 s shared; with 100 s left it runs alone, one at a
    time. At --parallel 1 the slowdown stands for another queue on the GPU, so it does not start."""
    stamps = tmp_path / "stamps"
    stamps.mkdir()
    jobs = [_stamped_job(stamps, "a", 50.0), _stamped_job(stamps, "b", 50.0)]
    monkeypatch.setattr(run_queue, "plan", lambda args, state: jobs)
    monkeypatch.setattr(run_queue, "WARMUP", None)
    (tmp_path / "s").mkdir()
    (tmp_path / "s" / "warm").touch()
    run_queue.main(["--out", str(tmp_path / "out"), "--state", str(tmp_path / "s"), "--parallel", parallel,
                    "--parallel_slowdown", "3", "--deadline", "100"])
    log = (tmp_path / "out" / "queue.log").read_text()
    assert "skip: a needs ~150 s" in log
    if parallel == "1":
        assert not list(stamps.iterdir()) and "stop: nothing else fits" in log
        return
    t = {f.name: float(f.read_text()) for f in stamps.iterdir()}
    assert "a fits only alone" in log and "start a (est 50 s)" in log
    assert t["b.start"] >= t["a.end"] or t["a.start"] >= t["b.end"]  # never side by side
    assert sorted(f.name for f in (tmp_path / "s" / "done").iterdir()) == ["a", "b"]


def test_skip_patterns_count_as_done(tmp_path, monkeypatch, capsys):
    ran = []
    jobs = [run_queue.Job("ft_rpo_full_noise_0.2", 1.0, [[sys.executable, "-c", "pass"]]),
            run_queue.Job("ft_ppo_noise_0.2", 1.0, [[sys.executable, "-c", "pass"]], after=("ft_rpo_full_noise_0.2",))]
    monkeypatch.setattr(run_queue, "plan", lambda args, state: jobs)
    monkeypatch.setattr(run_queue, "_run_job", lambda job, stop_at, log_dir: (ran.append(job.name), (True, ""))[1])
    (tmp_path / "s").mkdir()
    (tmp_path / "s" / "warm").touch()
    run_queue.main(["--out", str(tmp_path / "out"), "--state", str(tmp_path / "s"), "--skip", "ft_rpo_full_*"])
    assert ran == ["ft_ppo_noise_0.2"]  # the skipped job is not run, and what needs it may start
    run_queue.main(["--list", "--state", str(tmp_path / "s"), "--skip", "ft_rpo_full_*"])
    assert "skip" in capsys.readouterr().out


def test_only_runs_the_named_jobs_and_the_selection(tmp_path, capsys):
    run_queue.main(["--list", "--state", str(tmp_path), "--gammas", "--only", "ft_rpo_full_flicker_0.1_*"])
    lines = [ln.split() for ln in capsys.readouterr().out.splitlines()]
    pending = [ln[0] for ln in lines if ln[-1] not in ("skip", "done")]
    assert pending == ["select"] + [f"ft_rpo_full_flicker_0.1_noise_{s}" for s in ("0.15", "0.2", "0.25")]


def test_skipped_ablation_mdp_fine_tunes_from_the_committed_policy(tmp_path):
    args = run_queue.parse_args(["--list", "--state", str(tmp_path), "--gammas", "--skip", "rpo_lstm_mdp", "rpo_mdp"])
    names = _names(args, tmp_path)
    assert "rpo_lstm_mdp" not in names and "rpo_critic_mdp" in names
    cmd = _cmd(args, tmp_path, "ft_rpo_lstm_flicker_0.3")
    assert cmd[cmd.index("--init_from") + 1] == "checkpoints/rpo_lstm_mdp.pt"  # committed (H100 run)
    cmd = _cmd(args, tmp_path, "ft_rpo_noise_0.25")
    assert cmd[cmd.index("--init_from") + 1] == "checkpoints/rpo_mdp.pt"
    cmd = _cmd(args, tmp_path, "ft_rpo_critic_noise_0.25")  # not skipped: trained in the queue
    assert cmd[cmd.index("--init_from") + 1] == str(tmp_path / "logs" / "rpo_critic_mdp" / "policy_small.pt")


@pytest.mark.parametrize("argv", [["--deadline", "0", "--out", "x"], ["--ft_iterations", "0", "--list"], [],
                                  ["--parallel", "0", "--list"], ["--parallel_slowdown", "0.5", "--list"]])
def test_rejects_bad_options(argv, capsys):
    with pytest.raises(SystemExit):
        run_queue.parse_args(argv)
    assert "--" in capsys.readouterr().err


@pytest.mark.parametrize("argv, scale", [([], 1.0), (["--parallel", "3"], 2.5), (["--parallel_slowdown", "2.9"], 2.9),
                                         (["--parallel", "3", "--parallel_slowdown", "2.0"], 2.0)])
def test_estimates_are_scaled_when_the_gpu_is_shared(tmp_path, argv, scale):
    """Another queue beside this one (--parallel 1 --parallel_slowdown F) slows its jobs as much as its own would."""
    args = run_queue.parse_args(["--out", str(tmp_path / "out"), "--state", str(tmp_path), "--deadline", "1000"] + argv)
    sched = run_queue.Scheduler(args, tmp_path)
    sched.fresh = False
    assert sched._estimate(run_queue.Job("a", 100.0)) == pytest.approx(100.0 * scale)
    assert sched._estimate(run_queue.Job("b", 100.0, exclusive=True)) == pytest.approx(100.0)
    assert sched._estimate(run_queue.Job("c", 1000.0 / scale + 1.0)) is None  # does not fit the deadline


def test_agent_overrides_reach_every_run_and_retrain_ppo(tmp_path):
    floor = "actor.distribution_cfg.std_range=[0.3,2.0]"
    args = run_queue.parse_args(["--list", "--state", str(tmp_path), "--agent", floor])
    names = _names(args, tmp_path)
    assert "ppo_mdp" in names and names.index("ppo_mdp") < names.index("ft_ppo_flicker_0.3")
    for name in ("ppo_mdp", "ft_ppo_noise_0.2", "rpo_mdp"):
        cmd = _cmd(args, tmp_path, name)
        agent = cmd[cmd.index("--agent") + 1:]
        assert agent[:2] == ["algorithm.gamma=0.99", floor]
    cmd = _cmd(args, tmp_path, "ft_ppo_noise_0.2")
    assert cmd[cmd.index("--init_from") + 1] == str(tmp_path / "logs" / "ppo_mdp" / "policy_small.pt")


def test_naming_ppo_mdp_retrains_it_for_the_ppo_fine_tunings(tmp_path):
    """After a ppo config change, ``--only ppo_mdp 'ft_ppo_*'`` trains a new MDP policy and fine-tunes from it."""
    args = run_queue.parse_args(["--list", "--state", str(tmp_path), "--only", "ppo_mdp", "ft_ppo_*"])
    names = _names(args, tmp_path)
    assert names.index("ppo_mdp") < names.index("ft_ppo_flicker_0.3")
    cmd = _cmd(args, tmp_path, "ft_ppo_flicker_0.3")
    assert cmd[cmd.index("--init_from") + 1] == str(tmp_path / "logs" / "ppo_mdp" / "policy_small.pt")
    args = run_queue.parse_args(["--list", "--state", str(tmp_path), "--only", "ft_ppo_*"])
    cmd = _cmd(args, tmp_path, "ft_ppo_flicker_0.3")
    assert cmd[cmd.index("--init_from") + 1] == "checkpoints/ppo_mdp.pt"


def test_validation_pick_replaces_the_last_checkpoint(tmp_path):
    """--validate_trials N: each fine-tuning also runs pick_checkpoint on seed --select_seed, and its pick is the
    row."""
    args = run_queue.parse_args(["--list", "--state", str(tmp_path), "--validate_trials", "100"])
    (job,) = [j for j in run_queue.plan(args, tmp_path) if j.name == "ft_rpo_full_flicker_0.3"]
    log = tmp_path / "logs" / "rpo_full_flicker_0.3"
    assert job.commands[1][1:] == ["tools/pick_checkpoint.py", "--log_dir", str(log), "--scenario", "flicker_0.3",
                                   "--trials", "100", "--seed", "11", "--every", "100", "--min_iteration", "100"]
    assert job.outputs["rpo_full_flicker_0.3.pt"] == str(log / "policy_best.pt")
    assert job.outputs["rpo_full_flicker_0.3_pick.json"] == str(log / "pick.json")
    plain = run_queue.parse_args(["--list", "--state", str(tmp_path)])
    (base,) = [j for j in run_queue.plan(plain, tmp_path) if j.name == "ft_rpo_full_flicker_0.3"]
    assert len(base.commands) == 1 and base.outputs["rpo_full_flicker_0.3.pt"] == str(log / "policy_small.pt")
    assert job.est_s > base.est_s
    with pytest.raises(SystemExit):
        run_queue.parse_args(["--list", "--validate_trials", "-1"])


def test_ppo_picks_take_every_saved_checkpoint(tmp_path):
    """ppo's validation success peaks between the every-100 checkpoints: its picks take every saved one (the
    runner's save_interval), rpo_full's every 100th; the estimate counts the extra evaluations."""
    args = run_queue.parse_args(["--list", "--state", str(tmp_path), "--validate_trials", "500"])
    jobs = {j.name: j for j in run_queue.plan(args, tmp_path)}
    ppo, full = jobs["ft_ppo_noise_0.2"], jobs["ft_rpo_full_noise_0.2"]
    assert ppo.commands[1][ppo.commands[1].index("--every") + 1] == "50"
    assert ppo.commands[1][ppo.commands[1].index("--min_iteration") + 1] == "100"
    assert full.commands[1][full.commands[1].index("--every") + 1] == "100"
    plain = run_queue.parse_args(["--list", "--state", str(tmp_path)])
    base = {j.name: j for j in run_queue.plan(plain, tmp_path)}
    ppo_pick_s = ppo.est_s - base["ft_ppo_noise_0.2"].est_s
    full_pick_s = full.est_s - base["ft_rpo_full_noise_0.2"].est_s
    assert ppo_pick_s - full_pick_s == pytest.approx(4 * run_queue.PICK_EVAL_S)  # 100, 150, ..., 450 + last


def test_incumbents_compete_in_the_pick_and_ft_seed_reaches_training(tmp_path):
    """--incumbents: each row's committed checkpoint is a candidate of its pick; --ft_seed sets the fine-tunings'
    training seed; --incumbents without --validate_trials is refused."""
    args = run_queue.parse_args(["--list", "--state", str(tmp_path), "--validate_trials", "500", "--incumbents",
                                 "--ft_seed", "3"])
    (job,) = [j for j in run_queue.plan(args, tmp_path) if j.name == "ft_rpo_full_flicker_0.3"]
    train_cmd, pick_cmd = job.commands
    assert train_cmd[train_cmd.index("--seed") + 1] == "3"
    assert pick_cmd[-2:] == ["--incumbent", "checkpoints/rpo_full_flicker_0.3.pt"]
    assert pick_cmd[pick_cmd.index("--trials") + 1] == "500"
    plain = run_queue.parse_args(["--list", "--state", str(tmp_path), "--validate_trials", "500"])
    (base,) = [j for j in run_queue.plan(plain, tmp_path) if j.name == "ft_rpo_full_flicker_0.3"]
    assert "--incumbent" not in base.commands[1] and base.commands[0][base.commands[0].index("--seed") + 1] == "0"
    with pytest.raises(SystemExit):
        run_queue.parse_args(["--list", "--incumbents"])


def test_ft_init_starts_the_rpo_full_fine_tunings_from_the_given_policy(tmp_path):
    """--ft_init C: every rpo_full fine-tuning starts from C (a curriculum), the other algos keep their MDP policy;
    a missing file is refused."""
    args = run_queue.parse_args(["--list", "--state", str(tmp_path),
                                 "--ft_init", "checkpoints/rpo_full_flicker_0.4.pt"])
    jobs = {j.name: j for j in run_queue.plan(args, tmp_path)}
    train = jobs["ft_rpo_full_flicker_0.5"].commands[0]
    assert train[train.index("--init_from") + 1] == "checkpoints/rpo_full_flicker_0.4.pt"
    ppo = jobs["ft_ppo_flicker_0.5"].commands[0]
    assert ppo[ppo.index("--init_from") + 1] == "checkpoints/ppo_mdp.pt"
    plain = run_queue.parse_args(["--list", "--state", str(tmp_path)])
    (base,) = [j for j in run_queue.plan(plain, tmp_path) if j.name == "ft_rpo_full_flicker_0.5"]
    assert base.commands[0][base.commands[0].index("--init_from") + 1] == run_queue.COMMITTED_MDP
    with pytest.raises(SystemExit):
        run_queue.parse_args(["--list", "--ft_init", "checkpoints/no_such_policy.pt"])


def test_all_rows_fine_tunes_an_ablation_on_every_table_row(tmp_path):
    args = run_queue.parse_args(["--list", "--state", str(tmp_path), "--all_rows", "rpo_critic"])
    names = _names(args, tmp_path)
    expected = [f"ft_rpo_critic_{s}" for s in run_queue.TABLE_SCENARIOS]
    assert [n for n in names if n.startswith("ft_rpo_critic_")] == expected
    assert sum(n.startswith("ft_rpo_lstm_") for n in names) == len(run_queue.ABLATION_SCENARIOS)
    with pytest.raises(SystemExit):
        run_queue.parse_args(["--list", "--all_rows", "ppo"])
