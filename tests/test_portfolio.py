"""``wnchl train --portfolio K``: K searches that are the runs of their seeds, the best
kept on validation episodes, and a stop anywhere that a resume finishes the same."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
from test_es_toytask import register_toy
from test_heldout import _values
from test_rundir import _in_child, _strip

import wnchl
from wnchl import portfolio
from wnchl.cli import main
from wnchl.heldout import validation_seeds
from wnchl.rundir import CRASH_EXIT, RECOMMENDED
from wnchl.train import make_config, read_log, train

register_toy()


def _cfg(out: Path, **kw):
    # the held-out tests' toy config (ES1, pop 6, 12-step episodes), with a budget
    return make_config(_values(**{"max_evals": 80, "seed": 1, "out": str(out), **kw}))


def _genome(path: Path) -> np.ndarray:
    return wnchl.load_policy(path).rules


def test_searches_are_their_seeds_runs_and_the_pick_is_the_best_validated(tmp_path: Path):
    root = tmp_path / "pf"
    res = portfolio.train_portfolio(_cfg(root), 3, 4, progress="off")
    assert not res.interrupted
    share = (80 - 3 * 4) // 3  # the budget less the pick's episodes, shared out
    manifest = json.loads((root / portfolio.MANIFEST).read_text())
    assert manifest["search_evals"] == share and manifest["search_seeds"] == [3, 4, 5]
    spent = 0
    for i in range(3):  # search i is the plain run of seed 3·1 + i at the share
        ref = tmp_path / f"ref{i}"
        train(_cfg(ref, seed=3 + i, max_evals=share), progress="off")
        got = root / f"search{i}"
        assert _strip(read_log(got)) == _strip(read_log(ref))
        assert np.array_equal(_genome(got / RECOMMENDED), _genome(ref / RECOMMENDED))
        spent += read_log(ref)[-1]["evaluations"]
    # The pick, by hand: each search's recommended solution on the portfolio seed's
    # validation episodes, the best mean kept.
    task = wnchl.make_task("toy-target")
    seeds = validation_seeds(4, 1)
    means = [
        np.mean(
            [
                wnchl.rollout(
                    wnchl.load_policy(root / f"search{i}" / RECOMMENDED), task, seed=s, max_steps=12
                )
                for s in seeds
            ]
        )
        for i in range(3)
    ]
    best = int(np.argmax(means))
    pick = json.loads((root / portfolio.PICK).read_text())
    assert pick["picked"] == f"search{best}" and pick["seeds"] == seeds
    assert np.allclose([r["mean"] for r in pick["policies"]], means, rtol=0, atol=1e-12)
    assert pick["search_evaluations"] == spent and pick["total_evaluations"] == spent + 12
    assert pick["total_evaluations"] <= 80  # the searches and the pick within the budget
    assert (root / RECOMMENDED).read_bytes() == (root / f"search{best}" / RECOMMENDED).read_bytes()
    # Wherever a policy path goes, the portfolio directory means its pick.
    from wnchl.zoo import policy_file

    assert policy_file(str(root)) == root / RECOMMENDED


def test_a_kill_at_every_write_leaves_a_portfolio_that_resumes_to_the_same_pick(tmp_path: Path):
    ref = tmp_path / "ref"
    portfolio.train_portfolio(_cfg(ref, max_evals=40), 2, 2, progress="off")
    want = json.loads((ref / portfolio.PICK).read_text())
    points = 0
    for k in range(1, 200):
        root = tmp_path / f"k{k}"
        code = _in_child(
            lambda r=root: portfolio.train_portfolio(_cfg(r, max_evals=40), 2, 2, progress="off"),
            crash_at=k,
        )
        if code == 0:  # fewer than k writes: every crash point was visited
            break
        assert code == CRASH_EXIT
        points += 1
        if portfolio.is_portfolio(root):  # what a user does: resume, else start again
            portfolio.resume_portfolio(root, progress="off")
        else:
            portfolio.train_portfolio(_cfg(root, max_evals=40), 2, 2, progress="off")
        got = json.loads((root / portfolio.PICK).read_text())
        assert got == want, k
        assert (root / RECOMMENDED).read_bytes() == (ref / RECOMMENDED).read_bytes()
        for i in range(2):
            assert _strip(read_log(root / f"search{i}")) == _strip(read_log(ref / f"search{i}"))
    assert points >= 10  # the manifest, both searches' writes, the pick's two files


def test_a_race_picks_at_race_at_and_the_picked_search_goes_on_as_the_run_of_its_seed(
    tmp_path: Path,
):
    root = tmp_path / "race"
    res = portfolio.train_portfolio(_cfg(root), 3, 2, race_at=12, progress="off")
    assert not res.interrupted
    manifest = json.loads((root / portfolio.MANIFEST).read_text())
    assert manifest["race_at"] == 12 and manifest["search_evals"] == 12
    cut = json.loads((root / portfolio.CUT).read_text())
    best = cut["picked_index"]
    # The cut, by hand: every search's solution at 12 evaluations on the validation
    # episodes; the others stopped there, as the plain runs of their seeds.
    task = wnchl.make_task("toy-target")
    seeds = validation_seeds(2, 1)
    means, others = [], 0
    for i in range(3):
        ref = tmp_path / f"ref{i}"
        train(_cfg(ref, seed=3 + i, max_evals=12), progress="off")
        pol = wnchl.load_policy(ref / RECOMMENDED)
        means.append(np.mean([wnchl.rollout(pol, task, seed=s, max_steps=12) for s in seeds]))
        if i != best:
            assert _strip(read_log(root / f"search{i}")) == _strip(read_log(ref))
            others += read_log(ref)[-1]["evaluations"]
    assert best == int(np.argmax(means))
    assert np.allclose([r["mean"] for r in cut["policies"]], means, rtol=0, atol=1e-12)
    # The picked search went on with the rest of the budget: the run of its seed there.
    assert cut["final_evals"] == 80 - 2 * 3 - others
    ref = tmp_path / "winner"
    train(_cfg(ref, seed=3 + best, max_evals=cut["final_evals"]), progress="off")
    got = root / f"search{best}"
    assert _strip(read_log(got)) == _strip(read_log(ref))
    assert np.array_equal(_genome(got / RECOMMENDED), _genome(ref / RECOMMENDED))
    assert (root / RECOMMENDED).read_bytes() == (got / RECOMMENDED).read_bytes()
    pick = json.loads((root / portfolio.PICK).read_text())
    spent = others + read_log(ref)[-1]["evaluations"]
    assert pick["picked_index"] == best and pick["search_evaluations"] == spent
    assert pick["total_evaluations"] == spent + 6 <= 80
    assert read_log(ref)[-1]["evaluations"] > 12  # it did go on


def test_a_kill_at_every_write_leaves_a_race_that_resumes_to_the_same_pick(tmp_path: Path):
    def start(r: Path):
        return portfolio.train_portfolio(_cfg(r, max_evals=40), 2, 2, race_at=12, progress="off")

    ref = tmp_path / "ref"
    start(ref)
    want = json.loads((ref / portfolio.PICK).read_text())
    points = 0
    for k in range(1, 300):
        root = tmp_path / f"k{k}"
        code = _in_child(lambda r=root: start(r), crash_at=k)
        if code == 0:
            break
        assert code == CRASH_EXIT
        points += 1
        if portfolio.is_portfolio(root):
            portfolio.resume_portfolio(root, progress="off")
        else:
            start(root)
        assert json.loads((root / portfolio.PICK).read_text()) == want, k
        assert (root / RECOMMENDED).read_bytes() == (ref / RECOMMENDED).read_bytes()
        for i in range(2):
            assert _strip(read_log(root / f"search{i}")) == _strip(read_log(ref / f"search{i}"))
    assert points >= 12  # the searches' writes, the cut, the winner's writes, the pick


def test_the_cli_runs_resumes_and_refuses_a_portfolio_in_one_line(tmp_path: Path, capsys):
    root = tmp_path / "pf"
    conf = tmp_path / "run.toml"  # a config file (or a recipe) may ask for a portfolio
    conf.write_text(
        'task = "toy-target"\nes = "es1"\npop = 6\nmax_steps = 12\nmax_evals = 40\n'
        'plugins = ["test_es_toytask"]\nportfolio = 2\npick_episodes = 2\n'
    )
    args = ["train", "--config", str(conf), "--out", str(root), "--progress", "off"]
    assert main(args) == 0
    out = capsys.readouterr().out
    assert "<- picked" in out and "+ 4 for the pick" in out
    assert main(["train", "--resume", str(root), "--progress", "off", "--workers", "2"]) == 0
    assert out.splitlines()[-1] == capsys.readouterr().out.splitlines()[-1]  # the same pick
    for bad, why in [
        (["train", "--resume", str(root), "--max-evals", "90"], "cannot change 'max_evals'"),
        (["train", "--resume", str(root), "--portfolio", "3"], "cannot change 'portfolio'"),
        (["train", "--resume", str(root / "search0"), "--portfolio", "2"], "not a portfolio"),
        (args, "exists and is not empty; continue it with: wnchl train --resume"),
        ([*args[:4], str(tmp_path / "b"), "--max-evals", "3"], "leaves nothing for 2"),
        ([*args[:4], str(tmp_path / "b"), "--portfolio", "1"], "portfolio must be an integer"),
        (
            ["train", "--task", "toy-target", "--portfolio", "2", "--out", str(tmp_path / "c")],
            "give it as --max-evals",
        ),
        (
            ["train", "--task", "toy-target", "--pick-episodes", "3", "--max-evals", "30"],
            "pick_episodes goes with --portfolio",
        ),
        (
            ["train", "--task", "toy-target", "--race-at", "12", "--max-evals", "30"],
            "race_at goes with --portfolio",
        ),
        ([*args[:4], str(tmp_path / "b"), "--race-at", "18"], "leaves the picked search"),
        ([*args[:4], str(tmp_path / "b"), "--race-at", "0"], "race_at must be a positive"),
        (["train", "--resume", str(root), "--race-at", "12"], "cannot change 'race_at'"),
    ]:
        assert main(bad) == 2, bad
        err = capsys.readouterr().err.strip()
        assert why in err and len(err.splitlines()) == 1, err
    assert not (tmp_path / "b").exists() and not (tmp_path / "c").exists()
    manifest = root / portfolio.MANIFEST  # a damaged manifest stops the resume, in one line
    data = json.loads(manifest.read_text())
    for bad in ({**data, "searches": 10**9}, {**data, "format": "x"}, []):
        manifest.write_text(json.dumps(bad))
        assert main(["train", "--resume", str(root)]) == 2
        err = capsys.readouterr().err.strip()
        assert "not a wnchl portfolio manifest" in err and len(err.splitlines()) == 1, err


def test_zoo_add_of_a_portfolio_takes_its_pick_and_counts_every_search(
    tmp_path: Path, monkeypatch, capsys
):
    from wnchl import zoo
    from wnchl.evaluate import evaluate_policy
    from wnchl.experiments.marks import fresh_seeds

    zdir = tmp_path / "zoo"
    zdir.mkdir()
    monkeypatch.setattr(zoo, "ZOO_DIR", zdir)
    root = tmp_path / "pf"
    res = portfolio.train_portfolio(_cfg(root, max_evals=40), 2, 2, progress="off")
    assert main(["zoo", "add", "toy-pf", str(root), "--fresh", "3"]) == 0
    assert "of 2 searches" in capsys.readouterr().out
    (e,) = zoo.entries()
    assert e["evaluations"] == res.pick["total_evaluations"] <= 40
    pick = wnchl.load_policy(root / RECOMMENDED)
    want = evaluate_policy(pick, wnchl.make_task("toy-target"), fresh_seeds(3))
    assert (e["test_mean"], e["test_std"]) == (float(want.mean()), float(want.std()))
    assert main(["zoo", "add", "toy-pf2", str(root), "--fresh", "0"]) == 2
    (root / portfolio.PICK).unlink()
    assert main(["zoo", "add", "toy-pf3", str(root)]) == 2
    assert "has not picked yet" in capsys.readouterr().err


def test_an_interrupted_race_names_the_search_it_stopped_in(tmp_path: Path, capsys, monkeypatch):
    import types

    import wnchl.train as train_module

    real = train_module.resume

    def stopped(where, *, overrides=None, progress="auto", callback=None):
        if overrides and "max_evals" in overrides:  # the picked search going on: Ctrl-C
            return types.SimpleNamespace(interrupted=True)
        return real(where, overrides=overrides, progress=progress, callback=callback)

    monkeypatch.setattr(train_module, "resume", stopped)
    root = tmp_path / "race"
    conf = tmp_path / "run.toml"
    conf.write_text(
        'task = "toy-target"\nes = "es1"\npop = 6\nmax_steps = 12\nmax_evals = 60\n'
        'plugins = ["test_es_toytask"]\nportfolio = 3\npick_episodes = 2\nrace_at = 12\n'
    )
    args = ["train", "--config", str(conf), "--out", str(root), "--progress", "off"]
    assert main(args) == 130
    best = json.loads((root / portfolio.CUT).read_text())["picked"]
    err = capsys.readouterr().err
    assert f"interrupted in {root / best};" in err and "wnchl train --resume" in err
    monkeypatch.setattr(train_module, "resume", real)
    assert main(["train", "--resume", str(root), "--progress", "off"]) == 0
    assert f"a race: picked at 12 evaluations; {best} went on to" in capsys.readouterr().out


def test_plot_draws_a_portfolio_panel_from_its_files(tmp_path: Path, capsys) -> None:
    import pytest

    pytest.importorskip("matplotlib")
    from wnchl.commands.plot_portfolio import portfolio_data
    from wnchl.heldout import read_scores

    root = tmp_path / "race"
    portfolio.train_portfolio(
        _cfg(root, test_every=6, test_episodes=2), 3, 2, race_at=12, progress="off"
    )
    data = portfolio_data(root)
    cut = json.loads((root / portfolio.CUT).read_text())
    assert data["race_at"] == 12 and data["picked"] == cut["picked_index"]
    assert data["validation"] == [p["mean"] for p in cut["policies"]]
    for i, (x, y) in enumerate(data["searches"]):  # every search's own marks
        scores = read_scores(root / f"search{i}")
        assert list(x) == sorted(scores) and list(y) == [scores[m]["mean"] for m in sorted(scores)]
        assert x[-1] > 12 if i == data["picked"] else x[-1] == 12  # only the pick goes on
    png = tmp_path / "race.png"
    capsys.readouterr()
    assert main(["plot", str(root), str(root / "search0"), "--out", str(png)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "not both" in err
    assert main(["plot", str(root), "--out", str(png)]) == 0
    assert png.stat().st_size > 1000 and "1 portfolio(s)" in capsys.readouterr().out
    # Before any pick, what is on disk is drawn; a damaged cut is one line.
    (root / portfolio.PICK).unlink()
    (root / portfolio.CUT).write_text("{")
    assert main(["plot", str(root), "--out", str(png)]) == 2
    assert "cut.json: unreadable pick" in capsys.readouterr().err
    (root / portfolio.CUT).unlink()
    assert portfolio_data(root)["picked"] is None
    assert main(["plot", str(root), "--out", str(png)]) == 0
