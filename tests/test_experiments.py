"""Smoke runs of every experiment at a tiny budget, plus the pieces they are built from."""

from __future__ import annotations

import json
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from wnchl.errors import WnchlError
from wnchl.experiments import common, memory, rq1, rq2, rq3
from wnchl.experiments.common import BUDGETS, Execution

# Even smaller than the CLI's "tiny": a smoke test checks files and wiring, not results.
TINY = replace(
    BUDGETS["tiny"],
    es1_pop=3,
    es2_pop=4,
    vsr_steps=12,
    ant_steps=12,
    rq2_steps=12,
    mw_grid=(2, 12),
    pca_rollouts=1,
)
QUIET = Execution(progress="off", log=lambda m: None)


def _png_ok(path: Path) -> None:
    data = path.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    assert 2_000 < len(data) < 300_000


def test_rq1_smoke(tmp_path: Path) -> None:
    s = rq1.Settings(tasks=("vsr-worm-low", "ant-medium"))
    report = rq1.run(TINY, tmp_path, QUIET, s)
    res = json.loads((tmp_path / "rq1" / "rq1.json").read_text())
    assert set(res["tasks"]) == {"vsr-worm-low", "ant-medium"}
    for t in res["tasks"].values():
        assert len(t["scores"]["HL"]) == len(t["scores"]["NcHL"]) == TINY.runs
    for f in ("rq1_vsr_curves", "rq1_vsr_boxes", "rq1_ant_curves", "rq1_ant_boxes"):
        _png_ok(tmp_path / "rq1" / f"{f}.png")
    text = report.read_text()
    assert "TOST" in text and "vsr-worm-low" in text
    # The runs were trained with the experiment's settings.
    cfg = json.loads(
        (tmp_path / "runs/ant-medium/nchl-es2-w0uniform/seed1/config.json").read_text()
    )
    assert (cfg["es"], cfg["pop"], cfg["gens"], cfg["w0"], cfg["seed"]) == (
        "es2",
        4,
        2,
        "uniform",
        1,
    )


def test_rq2_smoke_and_conversion_identity(tmp_path: Path) -> None:
    s = rq2.Settings(tasks=("ant-medium",))
    rq2.run(TINY, tmp_path, QUIET, s)
    res = json.loads((tmp_path / "rq2" / "rq2.json").read_text())["tasks"]["ant-medium"]
    for f in ("rq2_approx_trend", "rq2_fitness_trend", "rq2_boxes"):
        _png_ok(tmp_path / "rq2" / f"{f}.png")
    # With M_w >= the episode length the window holds every update: WNcHL == NcHL (W0 = 0).
    np.testing.assert_allclose(np.asarray(res["f_wnchl"])[:, -1], res["f_nchl"], rtol=1e-9)
    n, w = res["neurons"], res["synapses"]
    assert (n, w) == (228, 28 * 128 + 128 * 64 + 64 * 8)
    assert res["memory_ratio"] == [2 * n / w, 12 * n / w]
    assert len(res["f_wnchl_direct"]) == TINY.runs and 0 <= res["mwu_p"] <= 1

    # A second call reuses the finished runs and cached scores (no retraining).
    logs = sorted((tmp_path / "runs").rglob("log.jsonl"))
    stamps = [p.stat().st_mtime_ns for p in logs]
    rq2.run(TINY, tmp_path, QUIET, s)
    assert [p.stat().st_mtime_ns for p in logs] == stamps


def test_rq3_smoke(tmp_path: Path) -> None:
    rq3.run(TINY, tmp_path, QUIET, rq3.Settings(tasks=("ant-medium",)))
    _png_ok(tmp_path / "rq3" / "rq3_pca_ant-medium.png")
    res = json.loads((tmp_path / "rq3" / "rq3.json").read_text())["tasks"]["ant-medium"]
    traj = res["mean_trajectories"]["Input"]
    assert set(traj) == set(rq3.MODELS)
    assert np.asarray(traj["HL"]).shape == (TINY.ant_steps, 2)


def test_memory_smoke(tmp_path: Path) -> None:
    s = memory.Settings(tasks=("vsr-worm-low",), targets=())
    memory.run(TINY, tmp_path, QUIET, s)
    _png_ok(tmp_path / "memory" / "memory.png")
    rows = json.loads((tmp_path / "memory" / "memory.json").read_text())["rows"]
    n, w = 3 + 3 + 7, 3 * 3 + 3 * 7
    got = {r["model"]: r for r in rows}
    assert got["HL"]["paper_values"] == 6 * w
    assert got["NcHL"]["paper_values"] == w + 5 * n
    assert got["WNcHL M_w=2"]["paper_values"] == 5 * n + 2 * n
    assert got["HL"]["optimize_paper"] == 120 and got["NcHL"]["optimize_paper"] == 46
    for r in rows:  # sizeof measured on the host equals the layout's count
        assert r["state_bytes"] == r["state_bytes_expected"]


def test_run_dir_with_other_settings_is_refused(tmp_path: Path) -> None:
    v = common.train_values(TINY, "vsr-worm-low", "nchl", "es1", seed=0)
    common.ensure_run(v, tmp_path, QUIET)
    with pytest.raises(WnchlError, match="other settings"):
        common.ensure_run({**v, "pop": 5}, tmp_path, QUIET)


def test_pca_helpers_against_naive() -> None:
    rng = np.random.default_rng(0)
    pts = rng.normal(size=(200, 3)) @ np.diag([5.0, 2.0, 0.3])
    mean, comp, explained = rq3.pca_fit(pts)
    vals, vecs = np.linalg.eigh(np.cov(pts.T))
    for k in range(2):  # the top eigenvectors of the covariance, up to sign
        ref = vecs[:, -1 - k]
        assert abs(abs(comp[k] @ ref) - 1) < 1e-9
        # explained variance: the component's eigenvalue over the sum of all of them
        assert explained[k] == pytest.approx(vals[-1 - k] / vals.sum(), rel=1e-9)
    a, b = np.ones((3, 2)), 3 * np.ones((1, 2))
    np.testing.assert_array_equal(rq3.mean_trajectory([a, b]), [[2, 2], [1, 1], [1, 1]])


def test_budgets_and_cli_errors(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from wnchl.cli import main

    paper = BUDGETS["paper"]
    assert (paper.runs, paper.es1_pop, paper.es1_gens, paper.es2_pop, paper.es2_gens) == (
        10,
        40,
        500,
        500,
        500,
    )
    assert BUDGETS["small"].mw_grid[0] == 2 and BUDGETS["small"].mw_grid[-1] == 1000
    assert (
        main(
            ["experiment", "rq1", "--budget", "tiny", "--out", str(tmp_path), "--tasks", "ant-nope"]
        )
        == 2
    )
    assert "unknown task" in capsys.readouterr().err
    assert main(["experiment", "memory", "--out", str(tmp_path), "--no-direct"]) == 2
    with pytest.raises(WnchlError):
        common.get_budget("huge")


def test_plots_without_matplotlib(monkeypatch: pytest.MonkeyPatch) -> None:
    from wnchl.experiments import plots

    monkeypatch.setitem(sys.modules, "matplotlib", None)
    with pytest.raises(WnchlError, match=r"wnchl\[plot\]"):
        plots.pyplot()


def _figures(monkeypatch) -> list:
    """Capture every figure the plots module saves (its texts stay inspectable)."""
    from wnchl.experiments import plots

    seen = []
    real = plots._save

    def keep(fig, path):
        seen.append(
            {
                "ylabels": [ax.get_ylabel() for ax in fig.axes],
                "xlabels": [ax.get_xlabel() for ax in fig.axes],
                "texts": [t.get_text() for t in fig.texts],
                "lines": [ln.get_label() for ax in fig.axes for ln in ax.get_lines()],
            }
        )
        return real(fig, path)

    monkeypatch.setattr(plots, "_save", keep)
    return seen


def test_figures_name_their_units_and_tests(tmp_path: Path, monkeypatch) -> None:
    from wnchl.experiments import plots
    from wnchl.targets import get_target

    seen = _figures(monkeypatch)
    y = {"HL": np.ones((2, 3)), "NcHL": np.zeros((2, 3))}
    plots.curve_grid({"worm-low": y}, tmp_path / "c.png", ylabel="best so far: x (m)")
    plots.boxes(
        {"g": {"HL": [1, 2], "NcHL": [2, 3]}},
        {"g": 0.3},
        tmp_path / "b.png",
        ylabel="test score (m)",
        ptitle="TOST p",
    )
    plots.pca_trajectories(
        {"Input": {"HL": np.zeros((4, 2))}}, tmp_path / "p.png", explained={"Input": [0.61, 0.25]}
    )
    rows = [
        {
            "network": "ant-high",
            "model": m,
            "state_bytes": s,
            "rule_bytes": 8256,
            "state_bytes_q7_avr": q,
        }
        for m, s, q in (("NcHL", 165520, 164260), ("WNcHL M_w=2", 5044, 1264))
    ]
    plots.memory_bars(rows, tmp_path / "m.png", [get_target("atmega328p")])
    curves, box, pca, mem = seen
    assert curves["ylabels"] == ["best so far: x (m)"] and curves["xlabels"] == ["generation"]
    assert box["ylabels"] == ["test score (m)"]
    assert any("H0 = the two means differ by more than 10 %" in t for t in box["texts"])
    assert pca["ylabels"] == ["PC 1 (61 % of variance)", "PC 2 (25 % of variance)"]
    # state against RAM, rules against flash: two panels, each with its own chip line
    assert mem["ylabels"] == ["state: RAM (B, log scale)", "rule tables: flash (B, log scale)"]
    assert any("2 KiB RAM" in s for s in mem["lines"]) and any(
        "32 KiB flash" in s for s in mem["lines"]
    )
    import wnchl

    units = {n: wnchl.make_task(n).fitness_unit for n in ("vsr-worm-low", "ant-medium")}
    assert units == {"vsr-worm-low": "m", "ant-medium": "progress"}


def test_plot_keeps_fitness_units_apart(tmp_path: Path, capsys) -> None:
    from PIL import Image
    from test_es_toytask import register_toy

    from wnchl.cli import main
    from wnchl.commands.plot import group_runs
    from wnchl.train import make_config, train

    register_toy()
    toy, vsr = tmp_path / "toy", tmp_path / "vsr"
    train(
        make_config(
            dict(task="toy-target", pop=4, gens=2, out=str(toy), plugins=["test_es_toytask"])
        ),
        progress="off",
    )
    train(
        make_config(dict(task="vsr-worm-low", pop=4, gens=2, max_steps=10, out=str(vsr))),
        progress="off",
    )
    groups = group_runs([str(toy), str(vsr)], "best_so_far", "gen")
    assert sorted(g["unit"] for g in groups.values()) == ["m", "return"]
    assert main(["plot", str(toy), str(vsr), "--out", str(tmp_path / "f.png")]) == 0
    assert "one panel per fitness unit (return, m)" in capsys.readouterr().out
    assert main(["plot", str(vsr), "--out", str(tmp_path / "one.png")]) == 0
    two, one = Image.open(tmp_path / "f.png").size, Image.open(tmp_path / "one.png").size
    assert two[0] == 2 * one[0] and two[1] == one[1]  # side by side, never one shared axis


def test_plot_groups_by_task_options_says_when_it_cuts_and_refuses_a_run_twice(
    tmp_path: Path, capsys
) -> None:
    from test_es_toytask import register_toy

    from wnchl.cli import main
    from wnchl.commands.plot import group_runs
    from wnchl.train import make_config, train

    register_toy()
    base = dict(task="toy-target", pop=4, plugins=["test_es_toytask"])
    runs = {  # name: (gens, task options)
        "a": (2, {}),
        "b": (4, {}),
        "short": (2, {"steps": 3}),
    }
    for name, (gens, kw) in runs.items():
        cfg = dict(base, gens=gens, task_kwargs=kw, out=str(tmp_path / name))
        train(make_config(cfg), progress="off")
    paths = [str(tmp_path / n) for n in runs]
    groups = group_runs(paths, "best_so_far", "gen")
    assert sorted(groups) == ["toy-target nchl es1", "toy-target nchl es1 (steps=3)"]
    assert int(groups["toy-target nchl es1"]["n"]) == 2
    assert len(groups["toy-target nchl es1"]["mean"]) == 2  # cut to the shorter run ...
    assert "cut to its shortest run's 2 points (longest 4)" in capsys.readouterr().out  # said
    assert main(["plot", paths[0], paths[0], "--out", str(tmp_path / "p.png")]) == 2
    assert "given twice" in capsys.readouterr().err
