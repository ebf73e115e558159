"""RQ2 over the learning study's runs: each kept mark's NcHL solution converted to
WNcHL M_w = 2 and scored on the held-out episodes, beside the WNcHL runs' own scores."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

import wnchl
from wnchl.cli import main
from wnchl.evaluate import evaluate_policy
from wnchl.experiments.marks import heldout_seeds, mark_policy_path, read_scores

ARGS = ["experiment", "learning", "--budget", "tiny", "--backend", "serial"]


def _study(out: Path) -> None:
    assert main([*ARGS, "--stage", "screen", "--arms", "es1", "--out", str(out)]) == 0
    transfer = [*ARGS, "--stage", "transfer", "--arms", "es1", "--runs", "1"]
    assert main([*transfer, "--tasks", "ant-medium", "--out", str(out)]) == 0


def test_rq2_converts_each_kept_solution_and_sets_it_beside_the_trained_wnchl(
    tmp_path: Path, capsys
) -> None:
    """Then: a continued run keeps the marks scored before, and a foreign file is refused."""
    out = tmp_path / "study"
    _study(out)
    runs = [out / f"runs/ant-medium/nchl/es1/seed{k}" for k in (0, 1)]
    for run in runs:  # every report mark's solution is kept, and it is the one scored
        for mark in (8, 16):
            meta = wnchl.load_policy(mark_policy_path(run, mark)).meta
            assert meta["mark"] == mark and meta["test_mean"] == read_scores(run)[mark]["mean"]
    assert main([*ARGS, "--stage", "rq2", "--out", str(out)]) == 0
    assert "as WNcHL M_w = 2" in capsys.readouterr().out
    rows = json.loads((out / "rq2.json").read_text())["rows"]
    assert [(r["arm"], r["mark"]) for r in rows] == [("es1", 8), ("es1", 16)]
    row = rows[1]
    # Independently: the kept rules rebuilt as a WNcHL policy, on the held-out episodes.
    task = wnchl.make_task("ant-medium")
    conv = []
    for run, got in zip(runs, row["nchl"], strict=True):
        pol = wnchl.load_policy(mark_policy_path(run, 16))
        w = wnchl.make_policy("wnchl", pol.sizes, pol.rules, mw=2, task="ant-medium")
        expected = evaluate_policy(w, task, heldout_seeds(2), max_steps=20)
        assert got["converted"] == float(expected.mean())
        assert got["mean"] == read_scores(run)[16]["mean"]
        conv.append(got["converted"])
    f_n = [r["mean"] for r in row["nchl"]]
    want = np.mean(conv) / np.mean(f_n) if np.mean(f_n) > 0 else None
    assert (row["ratio_converted"] is None) == (want is None)
    if want is not None:
        assert np.isclose(row["ratio_converted"], want)
    trained = read_scores(out / "runs/ant-medium/wnchl2/es1/seed0")[16]["mean"]
    assert [r["mean"] for r in row["trained"]] == [trained]
    md = (out / "rq2.md").read_text()
    assert "| ant-medium | `es1` | 16 | 2 |" in md and "0.14 / 0.83" in md
    # The conversions are cached: --report-only scores nothing and gives the same rows.
    assert main([*ARGS, "--stage", "rq2", "--report-only", "--out", str(out)]) == 0
    assert "as WNcHL" not in capsys.readouterr().out
    assert json.loads((out / "rq2.json").read_text())["rows"] == rows

    run = runs[0]
    kept = mark_policy_path(run, 16)
    before = kept.read_bytes()
    kept.unlink()  # a run scored before runs kept their marks: only recommended.policy
    # The confirm stage continues the run past 16; the 16 solution survives it.
    assert main([*ARGS, "--stage", "confirm", "--arms", "es1", "--out", str(out)]) == 0
    assert kept.read_bytes() == before
    assert wnchl.load_policy(run / "recommended.policy").meta["mark"] == 24
    # A kept file that is not the solution its mark scored is refused, not converted.
    pol = wnchl.load_policy(kept)
    bad = pol.__class__(**{**pol.__dict__, "meta": {**pol.meta, "test_mean": 12345.0}})
    bad.save(kept)
    assert main([*ARGS, "--stage", "rq2", "--out", str(out)]) == 2
    assert "is not the score recorded at 16 evaluations" in capsys.readouterr().err
    assert main([*ARGS, "--stage", "rq2", "--runs", "2", "--out", str(out)]) == 2
    assert "--runs does not apply to rq2" in capsys.readouterr().err
    empty = tmp_path / "empty"
    assert main([*ARGS, "--stage", "rq2", "--out", str(empty)]) == 2
    assert "run the study's stages first" in capsys.readouterr().err
