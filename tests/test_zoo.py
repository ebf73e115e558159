"""The policy zoo: `wnchl zoo` (--json), zoo:NAME wherever a policy path goes, `zoo add`,
and every shipped entry loads, matches its file and runs an episode."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest

import wnchl
from wnchl import zoo
from wnchl.cli import main
from wnchl.errors import WnchlError
from wnchl.es import random_policies


def check_entry(e: dict, directory: Path, max_steps: int | None = None) -> float:
    """An entry's file loads, agrees with the index, and scores one episode."""
    pol = wnchl.load_policy(directory / e["file"])
    assert (pol.task, pol.model, pol.mw) == (e["task"], e["model"], e["mw"]), e["name"]
    assert set(zoo.public(e)) == set(zoo.KEYS)
    assert isinstance(e["evaluations"], int) and e["evaluations"] > 0
    assert np.isfinite(e["test_mean"]) and e["test_std"] >= 0
    task = wnchl.make_task(e["task"])
    return wnchl.rollout(pol, task, seed=0, max_steps=max_steps)


@pytest.mark.parametrize("e", zoo.entries(), ids=lambda e: e["name"])
def test_every_shipped_entry_loads_matches_its_file_and_runs(e: dict) -> None:
    assert np.isfinite(check_entry(e, zoo.zoo_dir()))


def _study_run(tmp_path: Path, model: str = "wnchl", mw: int | None = 2) -> Path:
    run = tmp_path / "run"
    run.mkdir()
    pol = random_policies("nchl", (28, 128, 64, 8), 1, seed=4, task="ant-medium")[0]
    if model == "wnchl":
        pol = pol.with_model("wnchl", mw=mw)
    pol.save(run / "recommended.policy")
    (run / "config.json").write_text(json.dumps({"es": "pgpe", "task": "ant-medium"}))
    recs = [
        {"mark": 1000, "evaluations": 1000, "mean": 1.0, "std": 0.5, "episodes": 20},
        {"mark": 2000, "evaluations": 1998, "mean": 12.5, "std": 3.0, "episodes": 20},
    ]
    (run / "test_scores.jsonl").write_text("".join(json.dumps(r) + "\n" for r in recs))
    return run


def test_zoo_add_list_json_and_zoo_names_as_policy_paths(
    tmp_path: Path, monkeypatch, capsys
) -> None:
    zdir = tmp_path / "zoo"
    zdir.mkdir()
    monkeypatch.setattr(zoo, "ZOO_DIR", zdir)
    assert main(["zoo"]) == 0 and "empty" in capsys.readouterr().out
    run = _study_run(tmp_path)
    assert main(["zoo", "add", "ant-medium-wnchl2", str(run), "--fresh", "0"]) == 0
    capsys.readouterr()
    assert main(["zoo", "--json"]) == 0
    listed = json.loads(capsys.readouterr().out)
    assert listed == [
        {
            "name": "ant-medium-wnchl2",
            "task": "ant-medium",
            "model": "wnchl",
            "mw": 2,
            "strategy": "pgpe",
            "evaluations": 1998,
            "test_mean": 12.5,
            "test_std": 3.0,
        }
    ]
    assert main(["zoo"]) == 0
    line = capsys.readouterr().out
    assert "zoo:ant-medium-wnchl2" in line and "test 12.5 ± 3.0 progress (20 episodes)" in line
    (e,) = zoo.entries()
    check_entry(e, zdir, max_steps=20)
    # zoo:NAME wherever a policy path goes (one resolver: commands.eval / commands.export).
    assert main(["eval", "zoo:ant-medium-wnchl2", "--episodes", "1", "--max-steps", "20"]) == 0
    assert "ant-medium wnchl (mw=2): mean" in capsys.readouterr().out
    from wnchl.commands.eval import load_agent

    assert zoo.policy_file("zoo:ant-medium-wnchl2") == zdir / "ant-medium-wnchl2.policy"
    pol, task = load_agent("zoo:ant-medium-wnchl2", None)
    assert task == "ant-medium" and pol.mw == 2
    out = tmp_path / "c"
    assert main(["export", "zoo:ant-medium-wnchl2", "--out", str(out)]) == 0
    assert any(out.iterdir())
    # Replacing an entry keeps one of that name, in its place; unknown names are
    # one-line errors.
    assert main(["zoo", "add", "ant-medium-wnchl2b", str(run), "--fresh", "0"]) == 0
    capsys.readouterr()
    # An existing name is refused before any scoring (--fresh 5 would run episodes
    # first), and nothing changes; --replace replaces it.
    before = (zdir / "ant-medium-wnchl2.policy").read_bytes(), (zdir / "index.json").read_text()
    assert main(["zoo", "add", "ant-medium-wnchl2", str(run), "--fresh", "5"]) == 2
    err = capsys.readouterr()
    assert "zoo:ant-medium-wnchl2 exists" in err.err and "--replace" in err.err
    assert err.out == "" and err.err.count("\n") == 1
    after = (zdir / "ant-medium-wnchl2.policy").read_bytes(), (zdir / "index.json").read_text()
    assert after == before
    args = ["zoo", "add", "ant-medium-wnchl2", str(run), "--fresh", "0", "--replace"]
    assert main(args) == 0
    assert zoo.names() == ["ant-medium-wnchl2", "ant-medium-wnchl2b"]
    capsys.readouterr()
    assert main(["eval", "zoo:nope"]) == 2
    err = capsys.readouterr().err
    assert "no zoo policy 'nope' (ant-medium-wnchl2, ant-medium-wnchl2b;" in err
    assert err.count("\n") == 1
    assert main(["zoo", "add", "Bad Name", str(run)]) == 2
    assert main(["zoo", "add", "x", str(tmp_path)]) == 2


def test_a_broken_index_is_a_one_line_error(tmp_path: Path, monkeypatch) -> None:
    monkeypatch.setattr(zoo, "ZOO_DIR", tmp_path)
    (tmp_path / "index.json").write_text('[{"name": "a", "file": "../x.policy"}]')
    with pytest.raises(WnchlError, match="lacks task"):
        zoo.entries()
    entry = {k: 1 for k in zoo.KEYS} | {"name": "a", "file": "../x.policy"}
    (tmp_path / "index.json").write_text(json.dumps([entry]))
    with pytest.raises(WnchlError, match="file must be a .policy in the zoo"):
        zoo.resolve("zoo:a")
    assert zoo.resolve("runs/x/best.policy") == "runs/x/best.policy"


def test_zoo_add_takes_the_best_tested_mark_not_the_last(
    tmp_path: Path, monkeypatch, capsys
) -> None:
    zdir = tmp_path / "zoo"
    zdir.mkdir()
    monkeypatch.setattr(zoo, "ZOO_DIR", zdir)
    run = _study_run(tmp_path, model="nchl", mw=None)
    best = random_policies("nchl", (28, 128, 64, 8), 1, seed=9, task="ant-medium")[0]
    dataclasses.replace(best, meta={"mark": 1000}).save(run / "best_tested.policy")
    recs = [  # the last mark scores lower than the first (a noisy elite)
        {"mark": 1000, "evaluations": 990, "mean": 30.0, "std": 2.0, "episodes": 20},
        {"mark": 2000, "evaluations": 1998, "mean": 12.5, "std": 3.0, "episodes": 20},
    ]
    (run / "test_scores.jsonl").write_text("".join(json.dumps(r) + "\n" for r in recs))
    assert main(["zoo", "add", "ant-medium-nchl", str(run), "--fresh", "0"]) == 0
    (e,) = zoo.entries()
    assert (e["evaluations"], e["test_mean"], e["test_std"]) == (990, 30.0, 2.0)
    shipped = wnchl.load_policy(zdir / e["file"])
    assert np.array_equal(shipped.genome(), best.genome())


def test_zoo_add_scores_a_best_tested_pick_on_episodes_no_mark_has_seen(
    tmp_path: Path, monkeypatch, capsys
) -> None:
    from wnchl.evaluate import evaluate_policy
    from wnchl.experiments.marks import fresh_seeds, heldout_seeds

    zdir = tmp_path / "zoo"
    zdir.mkdir()
    monkeypatch.setattr(zoo, "ZOO_DIR", zdir)
    run = _study_run(tmp_path, model="nchl", mw=None)
    assert not set(fresh_seeds(50)) & set(heldout_seeds(50))
    assert main(["zoo", "add", "ant-medium-nchl", str(run), "--fresh", "2"]) == 0
    assert "12.5 ± 3.0 on the held-out episodes" in capsys.readouterr().out
    (e,) = zoo.entries()
    # Independently: the same policy on the two fresh episodes.
    want = evaluate_policy(
        wnchl.load_policy(run / "recommended.policy"), wnchl.make_task("ant-medium"), fresh_seeds(2)
    )
    assert (e["test_mean"], e["test_std"], e["test_episodes"]) == (
        float(want.mean()),
        float(want.std()),
        2,
    )
    assert e["evaluations"] == 1998  # still the mark's budget
    assert main(["zoo", "add", "ant-medium-nchl", str(run), "--fresh", "-1"]) == 2


def test_zoo_add_of_a_warm_started_train_run_scores_it_afresh_and_counts_its_start(
    tmp_path: Path, monkeypatch, capsys
) -> None:
    from test_es_toytask import register_toy

    from wnchl.evaluate import evaluate_policy
    from wnchl.experiments.marks import fresh_seeds
    from wnchl.train import make_config, train

    register_toy()
    zdir = tmp_path / "zoo"
    zdir.mkdir()
    monkeypatch.setattr(zoo, "ZOO_DIR", zdir)
    base = dict(task="toy-target", pop=6, out=str(tmp_path / "a"), plugins=["test_es_toytask"])
    train(make_config({**base, "gens": 3}), progress="off")  # 6 + 5 + 5 evaluations
    warm = {**base, "model": "wnchl", "mw": 2, "gens": 2, "out": str(tmp_path / "b")}
    start_file = tmp_path / "a" / "recommended.policy"  # records its evaluations
    train(make_config({**warm, "init_policy": str(start_file)}), progress="off")
    assert main(["zoo", "add", "toy-w2", str(tmp_path / "b"), "--fresh", "3"]) == 0
    assert "after a start found in" in capsys.readouterr().out
    (e,) = zoo.entries()
    rec = wnchl.load_policy(tmp_path / "b" / "recommended.policy")
    assert e["evaluations"] == rec.meta["evaluations"] + 16 == 11 + 16
    assert e["start"] == str(start_file) and "start" not in zoo.public(e)
    want = evaluate_policy(rec, wnchl.make_task("toy-target"), fresh_seeds(3))
    assert (e["test_mean"], e["test_std"], e["test_episodes"]) == (
        float(want.mean()),
        float(want.std()),
        3,
    )
    assert (e["model"], e["mw"], e["strategy"]) == ("wnchl", 2, "es1")
    capsys.readouterr()
    assert main(["zoo"]) == 0 and "; warm start" in capsys.readouterr().out
    # A train run has no held-out score to fall back on.
    assert main(["zoo", "add", "toy-w3", str(tmp_path / "b"), "--fresh", "0"]) == 2
    assert "--fresh" in capsys.readouterr().err


def test_a_tested_run_directory_names_its_held_out_pick(tmp_path: Path, capsys) -> None:
    # A run directory means its best.policy everywhere; a tested run says where the
    # held-out tests' pick is, on stderr (stdout may be a command's JSON).
    run = tmp_path / "run"
    run.mkdir()
    (run / "best.policy").write_text("{}")
    assert zoo.policy_file(str(run)) == run / "best.policy"
    assert capsys.readouterr().err == ""
    (run / "best_tested.policy").write_text("{}")
    assert zoo.policy_file(str(run)) == run / "best.policy"
    err = capsys.readouterr()
    assert err.out == "" and f"held-out tests picked {run / 'best_tested.policy'}" in err.err


def test_the_demo_verifies_the_tasks_best_weightless_entry() -> None:
    from wnchl import zoo
    from wnchl.demo import zoo_choice

    def e(name: str, task: str, model: str, mean: float) -> dict:
        return {"name": name, "task": task, "model": model, "test_mean": mean}

    zoo_entries = [
        e("a-nchl", "ant-medium", "nchl", 1245.0),
        e("a-w2", "ant-medium", "wnchl", 1222.0),
        e("a-w4", "ant-medium", "wnchl", 900.0),
        e("h-nchl", "ant-high", "nchl", 984.0),
    ]
    assert zoo_choice(zoo_entries, "ant-medium") == "a-w2"  # weightless first, then best
    assert zoo_choice(zoo_entries, "ant-high") == "h-nchl"  # none weightless: the best
    assert zoo_choice(zoo_entries, "vsr-worm-high") is None
    assert zoo_choice(zoo.entries(), "ant-medium") == "ant-medium-wnchl2"  # the shipped zoo
