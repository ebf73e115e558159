"""The cffi bridge driving simulators, and `wnchl verify` (lockstep + closed loop)."""

from __future__ import annotations

import dataclasses
import shutil

import numpy as np
import pytest

import wnchl
import wnchl.checks.verify as wv
from wnchl.checks.compare import ACTION_ABS
from wnchl.checks.verify import verify
from wnchl.export import c_controller
from wnchl.tasks.base import Task, register_task
from wnchl.tasks.runner import rollout

pytestmark = pytest.mark.skipif(
    shutil.which("cc") is None and shutil.which("gcc") is None,
    reason="needs a host C compiler (gcc)",
)


class ToyEnv:
    """A smooth, contracting system: closed-loop runs are not chaotic, so C must match."""

    observation_size = 4
    action_size = 2

    def __init__(self) -> None:
        self.m = np.array([[0.5, -0.3, 0.2, 0.1], [0.1, 0.4, -0.5, 0.3]])

    def reset(self, *, seed=None, options=None):
        self.x = np.random.default_rng(seed).normal(size=4)
        self.t = 0
        return self.x.copy(), {}

    def step(self, action):
        self.x = 0.8 * self.x + np.tanh(np.asarray(action) @ self.m)
        self.t += 1
        return self.x.copy(), -float(self.x @ self.x), False, self.t >= 60, {}

    def close(self):
        pass


register_task(
    "toy-verify", lambda name, **kw: Task(name, (4, 6, 2), None, lambda s: ToyEnv(), max_steps=60)
)


def toy_policy(model: str, seed: int = 0, mw: int | None = 2):
    rng = np.random.default_rng(seed)
    rows = 4 * 6 + 6 * 2 if model == "hl" else 12
    return wnchl.make_policy(
        model,
        (4, 6, 2),
        rng.uniform(-1, 1, (rows, 5)),
        mw=mw if model == "wnchl" else None,
        task="toy-verify",
    )


def test_c_controller_drives_the_episode_runner():
    p = toy_policy("wnchl")
    f_py = rollout(p, "toy-verify", seed=3)
    f_c = rollout(c_controller(p, dtype="float64", name="toy_roll"), "toy-verify", seed=3)
    assert f_c == pytest.approx(f_py, rel=1e-9)


@pytest.mark.parametrize("model", ["wnchl", "nchl", "hl"])
@pytest.mark.parametrize("dtype", ["float64", "float32"])
def test_verify_toy_passes(model, dtype):
    rep = verify(toy_policy(model), episodes=2, dtype=dtype, name=f"toy_{model}_{dtype}")
    assert rep.passed, rep.to_text()
    assert len(rep.episodes) == 2 and all(e.steps_python == 60 for e in rep.episodes)
    if dtype == "float64":
        assert rep.lockstep_max_abs <= 1e-9 and rep.fitness_max_rel_diff <= 1e-6
        assert all(e.closed_loop_matched_steps == 60 for e in rep.episodes)
    else:
        e = rep.episodes[0]
        assert e.lockstep_synced_max_abs <= 1e-4 and e.float32_floor_max_abs > 0
    assert rep.memory.state_bytes == rep.memory.state_bytes_expected


@pytest.mark.parametrize("dtype", ["float64", "float32"])
def test_verify_catches_a_wrong_export(monkeypatch, dtype):
    real = wv.to_cmodel

    def sabotaged(policy, **kw):
        cm = real(policy, **kw)
        rules = cm.rules.copy()
        rules[5, 3] += 1e-3  # one C value off by 1e-3
        return type(cm)(**{**cm.__dict__, "rules": rules, "name": cm.name + "_bad"})

    monkeypatch.setattr(wv, "to_cmodel", sabotaged)
    rep = verify(toy_policy("wnchl"), dtype=dtype)
    assert not rep.passed
    assert "lockstep" in rep.failures[0]
    if dtype == "float64":
        assert rep.episodes[0].chaotic is False  # the toy system is not chaotic: a real failure


def test_verify_cli_exit_codes(tmp_path, capsys, monkeypatch):
    from wnchl.cli import main

    path = toy_policy("nchl").save(tmp_path / "toy.policy")
    assert main(["verify", str(path), "--episodes", "1", "--json", str(tmp_path / "r.json")]) == 0
    out = capsys.readouterr().out
    assert "PASS" in out and "memory report" in out and (tmp_path / "r.json").exists()
    monkeypatch.setitem(ACTION_ABS, "float64", -1.0)  # nothing can pass
    assert main(["verify", str(path), "--task", "toy-verify"]) == 1
    assert "FAIL: lockstep" in capsys.readouterr().out
    assert main(["verify", str(path), "--task", "ant-medium"]) == 2
    assert "do not fit task" in capsys.readouterr().err


def test_cli_default_float32_also_gates_the_float64_closed_loop(tmp_path, capsys, monkeypatch):
    import json

    from wnchl.cli import main

    path = toy_policy("wnchl").save(tmp_path / "toy.policy")
    assert main(["verify", str(path), "--json", "--progress", "off"]) == 0
    data = json.loads(capsys.readouterr().out)  # --json alone: only the JSON on stdout
    assert data["dtype"] == "float32" and data["fitness_rel_tol"] is None  # reported only
    f64 = data["float64_build"]
    assert f64["dtype"] == "float64" and f64["fitness_rel_tol"] == 1e-6 and f64["passed"]
    assert f64["episodes"][0]["fitness_rel_diff"] <= 1e-6
    real = wv.verify

    def float64_fails(*a, **kw):  # a float64 build whose closed loop is off
        rep = real(*a, **kw)
        return dataclasses.replace(rep, passed=False) if kw["dtype"] == "float64" else rep

    monkeypatch.setattr(wv, "verify", float64_fails)
    assert main(["verify", str(path), "--progress", "off"]) == 1  # the default gates it
    assert main(["verify", str(path), "--dtype", "float64", "--progress", "off"]) == 1
    monkeypatch.setattr(wv, "verify", real)
    assert verify(toy_policy("wnchl"), dtype="float32").fitness_rel_tol is None


def test_demo_export_and_verify(tmp_path, capsys, monkeypatch):
    from wnchl.demo import export_and_verify

    path = toy_policy("wnchl").save(tmp_path / "toy.policy")
    assert export_and_verify(path, "toy-verify", tmp_path) is True
    out = capsys.readouterr().out
    assert (tmp_path / "c" / "policy.c").exists() and (tmp_path / "c" / "policy.h").exists()
    assert out.count("PASS") == 2 and "paper: ≈ 11 kB" in out
    monkeypatch.setitem(ACTION_ABS, "float64", -1.0)  # the demo reports a failed check
    assert export_and_verify(path, "toy-verify", tmp_path) is False


@pytest.mark.slow
@pytest.mark.parametrize("task_name", ["ant-medium", "vsr-worm-high"])
@pytest.mark.parametrize("model", ["wnchl", "nchl"])
def test_closed_loop_verify_on_simulators(task_name, model):
    task = wnchl.make_task(task_name)
    rng = np.random.default_rng(1)
    n = sum(task.sizes)
    p = wnchl.make_policy(
        model,
        task.sizes,
        rng.uniform(-1, 1, (n, 5)),
        mw=2 if model == "wnchl" else None,
        eta=task.fixed_eta,
        task=task_name,
    )
    rep = verify(p, episodes=1, dtype="float64", max_steps=60, name=f"sim_{model}")
    assert rep.passed, rep.to_text()
    e = rep.episodes[0]
    assert e.lockstep_max_abs <= 1e-9 and e.steps_python > 0
    # closed loop either matches Python or provably diverges from rounding alone
    assert e.fitness_rel_diff <= 1e-6 or e.chaotic
    rep32 = verify(p, episodes=1, dtype="float32", max_steps=60, name=f"sim32_{model}")
    assert rep32.passed, rep32.to_text()
