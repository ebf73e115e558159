"""The learning study runner: stages at the tiny budget, marks, reports, and exact
continuation (a killed stage, a confirm run continuing a screen run)."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from wnchl.checkpoint import read_checkpoint
from wnchl.cli import main
from wnchl.errors import WnchlError
from wnchl.experiments import learning
from wnchl.experiments.marks import _eta, heldout_seeds, read_scores
from wnchl.train import read_log

ARGS = ["experiment", "learning", "--budget", "tiny", "--backend", "serial"]


def _strip(recs):
    return [{k: v for k, v in r.items() if k not in ("wall_time", "test_time")} for r in recs]


def _log(run: Path):
    return [
        {k: v for k, v in r.items() if k not in ("gen_time", "wall_time")} for r in read_log(run)
    ]


def test_parse_arm_and_marks() -> None:
    arm = learning.parse_arm("pgpe[max_speed=0.3, pop=50, input_activation=identity]")
    assert arm.values == dict(es="pgpe", pop=50, max_speed=0.3, input_activation="identity")
    assert "[" not in arm.key and "max_speed0.3" in arm.key
    with pytest.raises(WnchlError, match="unknown arm"):
        learning.parse_arm("cma-42")
    b = learning.BUDGETS["study"]
    assert learning.marks_for(25_000, b) == list(range(1000, 25_001, 1000))
    assert learning.marks_for(2500, b) == [1000, 2000, 2500]
    # The held-out test episodes are fixed and disjoint from the training episodes.
    from wnchl.evaluate import episode_seeds

    train = {s for g in range(50) for i in range(100) for s in episode_seeds(0, g, i, 1)}
    assert heldout_seeds(20) == heldout_seeds(20) and not set(heldout_seeds(20)) & train


def test_progress_lines_estimate_the_time_left_from_the_runs_own_pace() -> None:
    # 1000 evaluations took 600 s: 2000 more take 20 min; a finished run says nothing.
    assert _eta({"evaluations": 1000, "wall_time": 600.0}, 3000) == ", ~20 min left"
    assert _eta({"evaluations": 3000, "wall_time": 600.0}, 3000) == ""
    assert _eta({"evaluations": 0, "wall_time": 0.0}, 3000) == ""


def test_screen_confirm_transfer_at_the_tiny_budget(tmp_path: Path, capsys) -> None:
    out = tmp_path / "study"
    arms = "es1,pgpe[max_speed=0.3]"
    assert main([*ARGS, "--stage", "screen", "--arms", arms, "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "[1/4]" in text and "[4/4]" in text and "16/16 evaluations" in text
    run = out / "runs/ant-medium/nchl/es1/seed0"
    scores = read_scores(run)
    assert sorted(scores) == [8, 16]
    rec = scores[16]
    assert rec["solution"] == "elite" and rec["episodes"] == 2 and len(rec["scores"]) == 2
    assert rec["evaluations"] <= 16 and rec["evaluations"] == read_log(run)[-1]["evaluations"]
    assert np.isclose(rec["mean"], np.mean(rec["scores"]))
    pol = __import__("wnchl").load_policy(run / "recommended.policy")
    ck = read_checkpoint(run)
    assert np.array_equal(pol.genome(), ck.state.elite)  # ES1 recommends its elite
    assert (
        read_scores(out / "runs/ant-medium/nchl/pgpe-max_speed0.3/seed1")[16]["solution"] == "mean"
    )
    md = (out / "screen.md").read_text()
    assert "`pgpe[max_speed=0.3]`" in md and "| ant-medium | nchl | `es1` | elite | 2 |" in md
    assert (out / "screen.png").stat().st_size > 1000
    data = json.loads((out / "screen.json").read_text())
    assert {r["arm"] for r in data["rows"]} == {"es1", "pgpe[max_speed=0.3]"}

    # confirm: the best two screen arms to 24 evaluations x 3 seeds; seeds 0, 1 continue
    # the screen's runs, and equal runs trained straight to 24.
    before = _log(run)
    assert main([*ARGS, "--stage", "confirm", "--out", str(out)]) == 0  # arms from the screen
    after = _log(run)
    assert after[: len(before)] == before and after[-1]["evaluations"] <= 24 < 24 + 3 + 1
    straight = tmp_path / "straight"
    assert main([*ARGS, "--stage", "confirm", "--arms", "es1", "--out", str(straight)]) == 0
    assert _log(straight / "runs/ant-medium/nchl/es1/seed0") == after
    assert _strip(read_scores(straight / "runs/ant-medium/nchl/es1/seed0").values()) == _strip(
        read_scores(run).values()
    )
    assert (out / "runs/ant-medium/nchl/es1/seed2").exists()
    # transfer: the confirm winner on the other nets and the VSR presets.
    assert main([*ARGS, "--stage", "transfer", "--out", str(out)]) == 0
    for net in ("ant-high/nchl", "ant-medium/wnchl2", "ant-high/wnchl2", "vsr-worm-high/nchl"):
        assert list((out / "runs" / net).iterdir()), net
    assert "vsr-biped-high" in (out / "transfer.md").read_text()


def test_a_stage_needs_its_previous_stage_and_refuses_foreign_runs(tmp_path: Path, capsys) -> None:
    assert main([*ARGS, "--stage", "confirm", "--out", str(tmp_path)]) == 2
    assert "finish the previous stage first" in capsys.readouterr().err
    assert main([*ARGS, "--stage", "screen", "--arms", "es1", "--out", str(tmp_path)]) == 0
    assert (
        main([*ARGS, "--stage", "screen", "--arms", "es1[sigma=0.2]", "--out", str(tmp_path)]) == 0
    )
    # Same directory name, other settings: refused, never mixed.
    run = tmp_path / "runs/ant-medium/nchl/es1/seed0"
    cfg = json.loads((run / "config.json").read_text())
    cfg["sigma"] = 0.5
    (run / "config.json").write_text(json.dumps(cfg))
    (run / "test_scores.jsonl").write_text("")
    assert main([*ARGS, "--stage", "screen", "--arms", "es1", "--out", str(tmp_path)]) == 2
    assert "other settings (sigma)" in capsys.readouterr().err
    assert main([*ARGS, "--stage", "screen", "--runs", "0", "--out", str(tmp_path)]) == 2
    assert learning.with_seeds(learning.BUDGETS["study"], "confirm", 5).confirm_seeds == 5
    assert main(["experiment", "rq1", "--stage", "screen", "--out", str(tmp_path)]) == 2


def test_until_pauses_every_run_and_the_same_command_without_it_continues(
    tmp_path: Path, capsys
) -> None:
    out, straight = tmp_path / "paused", tmp_path / "straight"
    screen = [*ARGS, "--stage", "screen", "--arms", "es1"]
    assert main([*screen, "--until", "12", "--out", str(out)]) == 0
    assert "(each paused at 12 at most)" in capsys.readouterr().out
    runs = [out / f"runs/ant-medium/nchl/es1/seed{s}" for s in (0, 1)]
    for run in runs:  # 12 is between the marks 8 and 16: each run stops at 8
        assert sorted(read_scores(run)) == [8] and read_log(run)[-1]["evaluations"] <= 8
    assert main([*screen, "--until", "12", "--out", str(out)]) == 0  # nothing to do
    assert "seed1: paused at mark 8" in capsys.readouterr().out
    assert main([*screen, "--out", str(out)]) == 0
    assert main([*screen, "--out", str(straight)]) == 0
    for run in runs:
        twin = straight / run.relative_to(out)
        assert _log(run) == _log(twin)
        assert _strip(read_scores(run).values()) == _strip(read_scores(twin).values())
    assert main([*screen, "--until", "4", "--out", str(tmp_path / "none")]) == 0
    assert "skipped (its first mark is past --until 4)" in capsys.readouterr().out
    for bad in (["--until", "0"], ["--until", "8", "--report-only"]):
        assert main([*screen, *bad, "--out", str(out)]) == 2
    assert main(["experiment", "rq1", "--until", "8", "--out", str(out)]) == 2
    assert "only apply to learning" in capsys.readouterr().err


@pytest.mark.slow
def test_stage_progress_counts_evaluations_and_starts_from_what_is_on_disk(
    tmp_path: Path, capsys
) -> None:
    import re

    out = tmp_path / "study"
    # one seed first: its 16 evaluations are on disk when the 2-seed stage starts
    assert (
        main([*ARGS, "--stage", "screen", "--arms", "es1", "--runs", "1", "--out", str(out)]) == 0
    )
    specs = learning.stage_specs(
        "screen", learning.BUDGETS["tiny"], out, [learning.parse_arm("es1")]
    )
    assert [s.seed for s in specs] == [0, 1]
    assert learning.evaluations_done(specs, out) == 16  # seed 0 at its budget, seed 1 absent
    capsys.readouterr()
    cmd = [*ARGS, "--stage", "screen", "--arms", "es1", "--progress", "lines", "--out", str(out)]
    assert main(cmd) == 0
    err = capsys.readouterr().err
    counts = [int(m) for m in re.findall(r"learning screen: (\d+)/32 eval", err)]
    # the display starts at 16 (seed 0 reused), rises with seed 1's generations, ends at 32
    assert counts and counts == sorted(counts) and counts[0] > 16 and counts[-1] == 32
    assert "(100 %)" in err.splitlines()[-1]
    assert learning.evaluations_done(specs, out) == 32


@pytest.mark.slow
def test_confirm_progress_counts_the_screened_seeds_from_the_start(tmp_path: Path, capsys) -> None:
    """Confirm continues the screen's seeds 0-1 (16 evaluations each) to 24 and adds seed
    2: seed 1's 16 count while seed 0 trains, so the bar and its ETA move from the start."""
    import re

    out = tmp_path / "study"
    assert main([*ARGS, "--stage", "screen", "--arms", "es1", "--out", str(out)]) == 0
    capsys.readouterr()
    cmd = [*ARGS, "--stage", "confirm", "--arms", "es1", "--progress", "lines", "--out", str(out)]
    assert main(cmd) == 0
    counts = [
        int(m) for m in re.findall(r"learning confirm: (\d+)/72 eval", capsys.readouterr().err)
    ]
    # 32 on disk; seed 0's 8 more evaluations show as 33..40 (before: no line until seed 1)
    assert counts and counts == sorted(counts) and 32 < counts[0] <= 40 and counts[-1] == 72


def test_a_stage_run_in_pieces_keeps_one_report_of_all_its_runs(tmp_path: Path) -> None:
    out = tmp_path / "study"
    piece = [*ARGS, "--stage", "screen", "--runs", "1", "--out", str(out)]
    assert main([*piece, "--arms", "es1"]) == 0
    assert main([*piece, "--arms", "pgpe"]) == 0  # rewrites screen.* with both arms

    def arms() -> set[str]:
        return {r["arm"] for r in json.loads((out / "screen.json").read_text())["rows"]}

    assert arms() == {"es1", "pgpe"}
    md = (out / "screen.md").read_text()
    assert "`es1`" in md and "`pgpe`" in md and "Runs at their budget: 2 of 2" in md
    # a report written before the JSON listed its runs: they come from its groups
    data = json.loads((out / "screen.json").read_text())
    del data["specs"]
    (out / "screen.json").write_text(json.dumps(data))
    assert main([*piece, "--arms", "es1", "--report-only"]) == 0
    assert arms() == {"es1", "pgpe"}
    # a run directory deleted since drops out; another budget's report is not merged
    import shutil

    shutil.rmtree(out / "runs/ant-medium/nchl/pgpe/seed0")
    assert main([*piece, "--arms", "es1", "--report-only"]) == 0
    assert arms() == {"es1"}
    specs = learning.reported_specs("screen", out, learning.BUDGETS["small"])
    assert specs == []


def test_a_stage_scores_each_best_tested_solution_on_fresh_episodes(tmp_path: Path) -> None:
    import wnchl
    from wnchl.evaluate import evaluate_policy
    from wnchl.experiments.marks import BEST_FRESH, fresh_seeds

    out = tmp_path / "study"
    args = [*ARGS, "--stage", "screen", "--arms", "es1", "--runs", "1", "--out", str(out)]
    assert main([*args, "--until", "8"]) == 0  # paused below its budget: not scored yet
    run = out / "runs/ant-medium/nchl/es1/seed0"
    assert not (run / BEST_FRESH).exists()
    assert main(args) == 0
    rec = json.loads((run / BEST_FRESH).read_text())
    best = wnchl.load_policy(run / "best_tested.policy")
    assert rec["mark"] == best.meta["mark"] and rec["episodes"] == 2
    # the same policy over the fresh seeds, scored here by hand
    seeds = fresh_seeds(2)
    assert set(seeds).isdisjoint(heldout_seeds(2))
    task = wnchl.make_task("ant-medium")
    want = evaluate_policy(best, task, seeds, max_steps=20)
    assert rec["scores"] == [float(v) for v in want]
    md = (out / "screen.md").read_text()
    per_run = md.split("Per run")[1].split("Arms")[0]
    assert f"| {rec['mean']:.0f} ± {rec['std']:.0f} @ {rec['mark']} |" in per_run
    # a cache of another mark is scored again; --report-only reads, never scores
    (run / BEST_FRESH).write_text(json.dumps({**rec, "mark": rec["mark"] + 1}))
    assert main([*args, "--report-only"]) == 0
    per_run = (out / "screen.md").read_text().split("Per run")[1].split("Arms")[0]
    assert f"@ {rec['mark']} | - |" in per_run  # best mark shown, its fresh score not
    assert main(args) == 0
    assert json.loads((run / BEST_FRESH).read_text()) == rec
    for damaged in ("{not json", "[1, 2]"):  # scored again, not a traceback
        (run / BEST_FRESH).write_text(damaged)
        assert main(args) == 0
        assert json.loads((run / BEST_FRESH).read_text()) == rec


def test_a_killed_stage_resumes_exactly(tmp_path: Path) -> None:
    cmd = [sys.executable, "-m", "wnchl.cli", *ARGS, "--stage", "screen", "--arms", "pgpe,es1"]
    full = tmp_path / "full"
    subprocess.run([*cmd, "--out", str(full)], check=True, capture_output=True)
    killed = tmp_path / "killed"
    for delay in (1.5, 3.0):  # two kills, at different points
        proc = subprocess.Popen([*cmd, "--out", str(killed)], stdout=subprocess.DEVNULL)
        time.sleep(delay)
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait()
    subprocess.run([*cmd, "--out", str(killed)], check=True, capture_output=True)
    for arm in ("pgpe", "es1"):
        for seed in (0, 1):
            a = full / f"runs/ant-medium/nchl/{arm}/seed{seed}"
            b = killed / f"runs/ant-medium/nchl/{arm}/seed{seed}"
            assert _log(a) == _log(b)
            assert _strip(read_scores(a).values()) == _strip(read_scores(b).values())


def test_report_only_tabulates_a_stage_under_way_and_trains_nothing(tmp_path: Path) -> None:
    out = tmp_path / "study"
    # One arm run to its budget, the other not started: a study interrupted between runs.
    assert main([*ARGS, "--stage", "screen", "--arms", "es1", "--out", str(out)]) == 0
    logs = {p: p.read_text() for p in out.glob("runs/**/log.jsonl")}
    args = [*ARGS, "--stage", "screen", "--arms", "es1,pgpe", "--out", str(out)]
    assert main([*args, "--report-only"]) == 0
    assert {p: p.read_text() for p in out.glob("runs/**/log.jsonl")} == logs  # nothing trained
    assert not (out / "runs/ant-medium/nchl/pgpe").exists()
    md = (out / "screen.md").read_text()
    assert "Runs at their budget: 2 of 4" in md and "--report-only" in md
    assert "| ant-medium | nchl | `es1` | elite | 2 |" in md
    assert "| ant-medium | nchl | `pgpe` | - | 0 |" in md  # listed, not started
    # Each run keeps the solution of its best-scoring mark beside the last one.
    run = out / "runs/ant-medium/nchl/es1/seed0"
    scores = read_scores(run)
    best_mark = max(scores, key=lambda m: (scores[m]["mean"], -m))
    best = __import__("wnchl").load_policy(run / "best_tested.policy")
    assert best.meta["mark"] == best_mark and best.meta["test_mean"] == scores[best_mark]["mean"]
    # The per-run table names that mark, and every run that has a test record.
    b = scores[best_mark]
    assert f"| {b['mean']:.0f} ± {b['std']:.0f} @ {best_mark} |" in md
    per_run = md.split("Per run")[1].split("Arms")[0]
    assert per_run.count("| ant-medium | nchl | `es1` | ") == 2
    assert "`pgpe`" not in per_run  # not started: no row


def test_transfer_ranks_only_confirm_arms_scored_on_every_seed(tmp_path: Path, capsys) -> None:
    """A confirm report keeps every arm that ran in it, also one paused before the budget
    (or left from an earlier choice of the screen's two best): transfer takes the winner
    among the finished arms and names the others, rather than refusing to start."""
    out = tmp_path / "study"
    confirm = [*ARGS, "--stage", "confirm", "--out", str(out)]
    assert main([*confirm, "--arms", "es1", "--until", "16"]) == 0  # each run paused at 16
    transfer = [*ARGS, "--stage", "transfer", "--tasks", "ant-medium", "--out", str(out)]
    capsys.readouterr()
    assert main(transfer) == 2  # no arm is finished
    err = capsys.readouterr().err
    assert "no arm has all its runs scored at 24 evaluations" in err and "es1 (0 of 3" in err
    assert main([*confirm, "--arms", "pgpe"]) == 0
    assert {r["arm"] for r in json.loads((out / "confirm.json").read_text())["rows"]} == {
        "es1",
        "pgpe",
    }
    capsys.readouterr()
    assert main(transfer) == 0
    said = capsys.readouterr().out
    assert "the confirm winner is pgpe" in said and "es1 (0 of 3 runs there)" in said
    runs = sorted(str(p.relative_to(out)) for p in out.glob("runs/ant-medium/wnchl2/*/seed*"))
    assert runs == ["runs/ant-medium/wnchl2/pgpe/seed0"]
    # --arms winner: more seeds of the winner (RQ2 wants >= 5 runs a side at 25k)
    assert main([*confirm, "--arms", "winner", "--runs", "4"]) == 0
    assert (out / "runs/ant-medium/nchl/pgpe/seed3").exists()
    assert not (out / "runs/ant-medium/nchl/es1/seed3").exists()
    assert main([*ARGS, "--stage", "screen", "--arms", "winner", "--out", str(out)]) == 2
    empty = [*ARGS, "--stage", "transfer", "--arms", "winner", "--out", str(tmp_path / "none")]
    capsys.readouterr()
    assert main(empty) == 2
    assert "no confirm report" in capsys.readouterr().err


def test_transfer_tasks_keeps_only_those_targets(tmp_path: Path, capsys) -> None:
    out = tmp_path / "study"
    args = [*ARGS, "--stage", "transfer", "--arms", "es1", "--runs", "1", "--out", str(out)]
    assert main([*args, "--tasks", "ant-medium"]) == 0
    runs = sorted(str(p.relative_to(out)) for p in out.glob("runs/*/*/*/seed*"))
    assert runs == ["runs/ant-medium/wnchl2/es1/seed0"]  # ant-medium's target is its WNcHL
    assert main([*args, "--tasks", "ant-low"]) == 2
    assert "transfer has no task ant-low" in capsys.readouterr().err
    # task/net picks one target of a task that has two.
    assert main([*args, "--tasks", "ant-high/wnchl2"]) == 0
    runs = sorted(str(p.relative_to(out)) for p in out.glob("runs/ant-high/*/*/seed*"))
    assert runs == ["runs/ant-high/wnchl2/es1/seed0"]
    assert main([*args, "--tasks", "ant-high/wnchl4"]) == 2
    assert "transfer has no task ant-high/wnchl4" in capsys.readouterr().err
    rq2 = [*ARGS, "--stage", "rq2", "--tasks", "ant-high/wnchl2", "--out", str(out)]
    assert main(rq2) == 2
    assert "not task/net" in capsys.readouterr().err
    screen = [*ARGS, "--stage", "screen", "--tasks", "ant-medium", "--out", str(out)]
    assert main(screen) == 2


def test_a_tied_mark_does_not_replace_the_best_tested_one() -> None:
    from wnchl.experiments.marks import is_new_best

    scores = {1000: {"mean": 5.0}, 2000: {"mean": 9.0}}
    assert is_new_best(2000, scores)
    scores[3000] = {"mean": 9.0}  # the same elite, scored again
    assert not is_new_best(3000, scores)
    scores[4000] = {"mean": 9.5}
    assert is_new_best(4000, scores) and not is_new_best(1000, scores)


@pytest.mark.slow
def test_the_committed_study_queue_runs_end_to_end_at_the_tiny_budget(tmp_path: Path) -> None:
    # experiments/learning/continue.sh is how a later session carries the study on: its
    # commands must exist and follow each other (confirm needs the screen, and so on).
    script = Path(__file__).parents[1] / "experiments/learning/continue.sh"
    out = tmp_path / "study"
    env = {**os.environ, "BUDGET": "tiny", "OUT": str(out)}
    env["PATH"] = f"{Path(sys.executable).parent}{os.pathsep}{env['PATH']}"
    proc = subprocess.run(["bash", str(script), "1"], env=env, capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr[-2000:]
    runs = out / "runs"
    assert sorted(p.name for p in (runs / "ant-medium/wnchl2/es1-reeval").iterdir()) == [
        f"seed{s}" for s in range(5)
    ]
    assert {p.name for p in (runs / "ant-medium/nchl").iterdir()} >= {
        learning.parse_arm(a).key for a in learning.SCREEN_ARMS
    }
    rq2 = (out / "rq2.md").read_text()
    assert "| ant-medium | `es1-reeval` | 16 | 5 |" in rq2  # >= 5 runs a side at the mark
    win = learning.confirm_winner(out, learning.BUDGETS["tiny"]).name
    assert f"| ant-medium | `{win}` | 24 | 5 |" in rq2, rq2  # and at the confirm budget
    for stage in ("screen", "confirm", "transfer"):
        assert (out / f"{stage}.md").exists(), stage
    # the portfolio step: six recipe runs and the best-of-two table over their pairs
    assert len(list((out / "portfolio/ant-fast-12500").glob("seed*/recommended.policy"))) == 6
    assert "| `ant-fast-12500` | 6 |" in (out / "portfolio/best_of_two.md").read_text()
    # Its pairs (2s, 2s + 1) are picked as `train --portfolio 2 --seed s` picks: seed 1's
    # portfolio runs the same two searches (16 evaluations each after its 2 x 10
    # validation episodes) and keeps the one the table's second portfolio keeps.
    pf = tmp_path / "pf"
    tiny = ["--pop", "4", "--parents", "1", "--test-every", "8", "--test-episodes", "2"]
    cmd = ["train", "--recipe", "ant-fast", "--max-evals", "52", *tiny, "--max-steps", "20"]
    assert (
        main([*cmd, "--portfolio", "2", "--seed", "1", "--out", str(pf), "--progress", "off"]) == 0
    )
    picked = json.loads((pf / "pick.json").read_text())["picked"]
    held = read_scores(pf / picked)
    table = json.loads((out / "portfolio/best_of_two.json").read_text())[0]
    assert len(table["portfolio"]) == 3
    assert table["portfolio"][1] == held[max(held)]["mean"]
