"""``wnchl pick``: the best of several policies on validation episodes of their own."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

import wnchl
from wnchl.cli import main
from wnchl.evaluate import eval_seeds
from wnchl.heldout import fresh_seeds, heldout_seeds, validation_seeds

TASK = "gym:Pendulum-v1"


def _save(tmp_path: Path, name: str, seed: int) -> Path:
    sizes = wnchl.make_task(TASK).sizes
    rules = np.random.default_rng(seed).uniform(-1, 1, (sum(sizes), 5))
    pol = wnchl.make_policy("nchl", sizes, rules, eta=0.05, w0="uniform", seed=seed, task=TASK)
    return pol.save(tmp_path / f"{name}.policy")


def test_pick_keeps_the_best_mean_on_the_validation_episodes(tmp_path: Path, capsys) -> None:
    paths = [_save(tmp_path, f"p{k}", k) for k in range(3)]
    out, js = tmp_path / "picked.policy", tmp_path / "pick.json"
    args = ["pick", *map(str, paths), "--episodes", "4", "--seed", "2", "--progress", "off"]
    assert main([*args, "--out", str(out), "--json", str(js)]) == 0
    # the reference: each policy rolled out by hand on the same seeds
    seeds = validation_seeds(4, 2)
    task = wnchl.make_task(TASK)
    means = [
        np.mean([wnchl.rollout(wnchl.load_policy(p), task, seed=s) for s in seeds]) for p in paths
    ]
    best = int(np.argmax(means))
    data = json.loads(js.read_text())
    assert data["seeds"] == seeds and data["picked"] == str(paths[best])
    assert data["evaluations"] == 12  # 4 episodes x 3 policies, spent by the pick
    assert np.allclose([r["mean"] for r in data["policies"]], means, rtol=0, atol=1e-9)
    assert out.read_bytes() == paths[best].read_bytes()
    assert f"{paths[best]}" in [
        ln.split()[0] for ln in capsys.readouterr().out.splitlines() if "<- picked" in ln
    ]
    # its episodes are none of training's held-out tests, fresh episodes or eval rollouts
    assert not set(validation_seeds(20)) & (
        set(heldout_seeds(20)) | set(fresh_seeds(20)) | set(eval_seeds(0, 20))
    )


def test_pick_ties_go_to_the_first_and_mistakes_are_one_line(tmp_path: Path, capsys) -> None:
    a = _save(tmp_path, "a", 0)
    b = tmp_path / "b.policy"
    b.write_bytes(a.read_bytes())  # the same policy: a tie
    js = tmp_path / "tie.json"
    assert (
        main(["pick", str(b), str(a), "--episodes", "2", "--progress", "off", "--json", str(js)])
        == 0
    )
    assert json.loads(js.read_text())["picked"] == str(b)
    assert main(["pick", str(a)]) == 2
    assert "two or more policies" in capsys.readouterr().err
    assert main(["pick", str(a), str(tmp_path / "none.policy")]) == 2
    assert "no such policy file" in capsys.readouterr().err
    assert main(["pick", str(a), "zoo:ant-medium-nchl", "--progress", "off"]) == 2
    assert "pick compares policies on one task" in capsys.readouterr().err
    assert main(["pick", str(a), str(b), "--out", str(a)]) == 2  # never over a policy
    assert "would overwrite a policy file" in capsys.readouterr().err
