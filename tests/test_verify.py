"""The cffi bridge driving simulators, and `wnchl verify` (lockstep + closed loop)."""

from __future__ import annotations

import dataclasses
import shutil

import numpy as np
import pytest

import wnchl
import wnchl.checks.verify as wv
from wnchl.checks.compare import ACTION_ABS, FITNESS_REL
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
    one = rep.episodes[0].float64_synced_max_abs  # from Python's state, one step: off too
    assert one is not None and one > 1e-8  # the bound is 1e-9
    if dtype == "float64":
        assert rep.episodes[0].chaotic is False  # the toy system is not chaotic: a real failure


def test_verify_cli_exit_codes(tmp_path, capsys, monkeypatch):
    from wnchl.cli import main

    path = toy_policy("nchl").save(tmp_path / "toy.policy")
    assert main(["verify", str(path), "--episodes", "1", "--json", str(tmp_path / "r.json")]) == 0
    out = capsys.readouterr().out
    assert "PASS" in out and "memory report" in out and (tmp_path / "r.json").exists()
    monkeypatch.setitem(ACTION_ABS, "float64", -1.0)  # nothing can pass
    monkeypatch.setattr(wv, "LOCKSTEP_FLOOR_FACTOR", -1.0)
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
    # issue 13: the float32 closed loop is judged too (its own tolerance, TOST if chaotic)
    assert data["dtype"] == "float32" and data["fitness_rel_tol"] == FITNESS_REL["float32"]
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
    assert verify(toy_policy("wnchl"), dtype="float32").fitness_rel_tol == FITNESS_REL["float32"]


def test_demo_export_and_verify(tmp_path, capsys, monkeypatch):
    from wnchl.demo import export_and_verify

    path = toy_policy("wnchl").save(tmp_path / "toy.policy")
    assert export_and_verify(path, "toy-verify", tmp_path) is True
    out = capsys.readouterr().out
    assert (tmp_path / "c" / "policy.c").exists() and (tmp_path / "c" / "policy.h").exists()
    assert out.count("PASS") == 2 and "paper: ≈ 11 kB" in out
    monkeypatch.setitem(ACTION_ABS, "float64", -1.0)  # the demo reports a failed check
    monkeypatch.setattr(wv, "LOCKSTEP_FLOOR_FACTOR", -1.0)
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


def _sabotage(monkeypatch, rel: float = 1e-6, lsb: bool = False):
    """One rule of the C export off by ``rel`` relative (float) or one LSB (fixed)."""
    real = wv.to_cmodel

    def sabotaged(policy, **kw):
        cm = real(policy, **kw)
        if cm.fixed is not None and lsb:
            fixed = dict(cm.fixed)
            tables = [dict(t) for t in fixed["tables"]]
            c = next(t for t in tables if t["cname"] == "C")
            c["values"] = c["values"].copy()
            c["values"][5] += 1 if c["values"][5] < 127 else -1
            fixed["tables"] = tables
            return type(cm)(**{**cm.__dict__, "fixed": fixed, "name": cm.name + "_lsb"})
        rules = cm.rules.copy()
        i = int(np.argmax(np.abs(rules[:, 3])))  # the largest C: it acts on every step
        rules[i, 3] *= 1 + rel
        return type(cm)(**{**cm.__dict__, "rules": rules, "name": cm.name + "_rel"})

    monkeypatch.setattr(wv, "to_cmodel", sabotaged)


@pytest.fixture(scope="module")
def trained_toy(tmp_path_factory):
    """A policy really trained (ES2, a few generations) on the toy task."""
    from wnchl.train import make_config, train

    out = tmp_path_factory.mktemp("toy-run") / "run"
    cfg = make_config(
        dict(task="toy-verify", model="nchl", es="es2", pop=16, gens=6, seed=1, out=str(out))
    )
    train(cfg, progress="off")
    return wnchl.load_policy(out / "best.policy")


def test_verify_passes_on_a_trained_policy_and_fails_on_a_sabotaged_one(trained_toy, monkeypatch):
    rep = verify(trained_toy, episodes=2, name="trained_ok")
    assert rep.passed, rep.to_text()
    assert rep.lockstep_floor is not None and rep.lockstep_tol >= 1e-9
    _sabotage(monkeypatch, rel=1e-6)
    bad = verify(trained_toy, episodes=2, name="trained_bad")
    assert not bad.passed and "lockstep" in bad.failures[0], bad.to_text()
    assert bad.lockstep_max_abs > 10 * bad.lockstep_tol  # far out, not marginal


def test_fixed_verify_is_exact_and_catches_one_lsb(trained_toy, monkeypatch):
    rep = verify(trained_toy, episodes=2, arithmetic="fixed", name="trained_fx")
    assert rep.passed and rep.closed_loop_verdict == "exact", rep.to_text()
    assert rep.lockstep_max_abs == 0 and rep.lockstep_tol == 0
    _sabotage(monkeypatch, lsb=True)
    bad = verify(trained_toy, episodes=2, arithmetic="fixed", name="trained_fx_bad")
    assert not bad.passed and "bit-identical" in bad.failures[0], bad.to_text()


def test_chaotic_closed_loop_is_judged_by_tost(monkeypatch):
    from wnchl.checks.verify import _judge_closed_loop

    class E:
        def __init__(self, seed, f_c, f_py):
            self.seed, self.fitness_c, self.fitness_python = seed, f_c, f_py
            self.steps_c = self.steps_python = 60
            self.fitness_rel_diff = wv.rel_diff(f_c, f_py)
            self.chaotic = True

    rng = np.random.default_rng(0)
    same = [E(s, *rng.normal(10, 3, 2)) for s in range(40)]
    fails, notes = [], []
    assert _judge_closed_loop(same, 1e-6, False, fails, notes)[0] == "equivalent" and not fails
    shifted = [E(s, rng.normal(25, 3), rng.normal(10, 3)) for s in range(40)]
    assert _judge_closed_loop(shifted, 1e-6, False, fails, notes)[0] == "failed"
    assert "not shown equivalent" in fails[0]
    few = [E(s, *rng.normal(10, 3, 2)) for s in range(3)]
    fails = []
    assert _judge_closed_loop(few, 1e-6, False, fails, notes)[0] == "inconclusive" and not fails


def test_a_chaotic_trained_controller_is_not_failed_by_one_lucky_draw():
    """zoo:vsr-worm-high-nchl amplifies rounding over its 3600 steps (its weights are
    plastic). float64: one permutation's drift was 3.3e-2 and the C's 2.8e-1, a false
    FAIL; other permutations drift 8.8e-3 to 2.3e-1, and the floor is now their maximum.
    float32: C's largest synced one-step error (8.5e-4) exceeded numpy's (7.7e-4), a
    false FAIL of a per-step "no worse than numpy"; the allowance is now 4x numpy's."""
    from wnchl import zoo

    pol = wnchl.load_policy(zoo.path_of("vsr-worm-high-nchl"))
    rep = verify(pol, episodes=1, dtype="float64", name="zoo_worm")
    assert rep.passed, rep.to_text()
    e = rep.episodes[0]
    assert e.lockstep_max_abs > 1e-3  # the drift is real: this is the chaotic case
    assert e.lockstep_floor_max_abs is not None and e.lockstep_floor_max_abs > 0.05
    rep32 = verify(pol, episodes=1, dtype="float32", name="zoo_worm32")
    assert rep32.passed, rep32.to_text()
    e32 = rep32.episodes[0]
    assert e32.lockstep_synced_max_abs is not None and e32.numpy_synced_max_abs is not None
    assert e32.lockstep_synced_max_abs > 1e-4  # large state: beyond the fixed bound
    # WNcHL's C sums its window in one scalar order: 0.25x-3.2x numpy's float32 error on
    # zoo:ant-medium-wnchl2 (seeds 0-3; 0.7x-6.9x with libm's tanhf, seed 1: 1.5e-3 vs
    # 2.2e-4, before the C took its own float32 tanh), correct code all the same.
    wn = wnchl.load_policy(zoo.path_of("ant-medium-wnchl2"))
    rep_wn = verify(wn, episodes=2, dtype="float32", name="zoo_wn32")
    assert rep_wn.passed, rep_wn.to_text()
    assert any(_ratio(e) > 2 for e in rep_wn.episodes), (
        "the case that a 'no worse than numpy' rule would fail is no longer exercised"
    )


def test_float64_drift_beyond_the_floor_is_judged_one_step_at_a_time(monkeypatch):
    """A float64 C can drift from Python far beyond the floor of the reordered Python
    models when the update's arithmetic differs: the floor's reorderings change sums, not
    the update, and the weights (1e3) amplify a one-ulp difference in an update on one
    trajectory and not the next. zoo:vsr-biped-high-nchl drifted 9.7e-9, 44x the floor,
    while the Python NcHL updated by one BLAS product; since Python runs the export's own
    update loop (wnchl/models/nchl_update.py) it drifts 3e-10, within it.
    The case is made here for sure: Python's update is rounded up by one ulp every step
    (a correct update rounded another way), and the floor comes from unreordered copies
    of the same Python (0, so the bound is the fixed 1e-9). Set to Python's state each
    step, the C must still agree to 1e-9, and a wrong export does not (the sabotage test
    above fails on both figures)."""
    from wnchl import zoo
    from wnchl.checks import verify as verify_module
    from wnchl.models import nchl_update

    exact = nchl_update._numpy_update

    def rounded_up(w, *args):
        exact(w, *args)
        w[...] = np.nextafter(w, np.inf)

    monkeypatch.setenv("WNCHL_NCHL_KERNEL", "0")
    monkeypatch.setattr(nchl_update, "_numpy_update", rounded_up)
    monkeypatch.setattr(
        verify_module, "floor_controllers", lambda policy, dtype: [policy.controller(dtype)]
    )
    pol = wnchl.load_policy(zoo.path_of("vsr-biped-high-nchl"))
    rep = verify(pol, episodes=1, dtype="float64", name="zoo_biped")
    assert rep.passed, rep.to_text()
    e = rep.episodes[0]
    assert e.lockstep_floor_max_abs == 0
    assert e.lockstep_max_abs > 1e-9  # the drift case
    assert e.float64_synced_max_abs is not None and e.float64_synced_max_abs <= 1e-9
    assert any("free-running drift" in n for n in rep.notes)


def _ratio(e) -> float:
    return e.lockstep_synced_max_abs / e.numpy_synced_max_abs
