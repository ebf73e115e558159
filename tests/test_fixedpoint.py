"""Integer fixed-point controllers (issue 13): formats, Python model, C on every target.

The Python model (wnchl.fixedpoint) and the C runtime (wnchl_kernel_fixed.h) are two
implementations of the same integer definitions (docs/export.md), so they must agree
bit for bit: on the host through cffi, and on every emulated chip; a naive scalar
implementation (tests/naive.py) checks the numpy vectorisation on its own.
"""

from __future__ import annotations

import math
import os
import re
from fractions import Fraction

import naive
import numpy as np
import pytest

import wnchl
from wnchl.errors import WnchlError
from wnchl.export import ExportError, c_controller, to_cmodel
from wnchl.fixedpoint.formats import (
    FORMATS,
    bitlen,
    observations,
    quantise,
    rnd,
    rule_exponent,
    shr,
    tanh_fixed,
    to_zfrac,
)
from wnchl.fixedpoint.models import neuron_rules
from wnchl.models.bounds import RULE_BOUND
from wnchl.nets import Net

FMTS = list(FORMATS.values())


def random_policy(model, sizes=(6, 9, 5, 3), mw=2, seed=0, scale=1.0, **kw):
    rng = np.random.default_rng(seed)
    shape = Net(sizes).table_shape(model)
    return wnchl.make_policy(
        model,
        sizes,
        rng.uniform(-scale, scale, shape),
        mw=mw if model == "wnchl" else None,
        **kw,
    )


def run(ctrl, obs):
    ctrl.reset()
    return np.array([ctrl.step(o) for o in obs])


# ---- rounding, exponents, quantisers, tanh tables ------------------------------------


def test_shifts_are_floor_and_round_half_up_for_every_sign():
    rng = np.random.default_rng(0)
    v = rng.integers(-(2**40), 2**40, 400)
    v[:6] = [0, -1, 1, -(2**40), 2**40 - 1, -3]
    for s in (-5, 0, 1, 3, 7, 15, 31, 61, 70):
        want_floor = [math.floor(Fraction(int(x)) / Fraction(2) ** s) for x in v]
        want_round = [math.floor(Fraction(int(x)) / Fraction(2) ** s + Fraction(1, 2)) for x in v]
        assert shr(v, s).tolist() == want_floor
        assert rnd(v, s).tolist() == want_round
        # per-element shifts (the batched path) give the same
        ss = np.full(v.shape, s)
        assert shr(v, ss).tolist() == want_floor and rnd(v, ss).tolist() == want_round
    assert bitlen(np.array([0, 1, -1, 2**52, -(2**31)])).tolist() == [0, 1, 1, 53, 32]


@pytest.mark.parametrize("fmt", FMTS, ids=lambda f: f.name)
def test_rule_exponents_use_the_whole_range_and_hold_the_rule_bound(fmt):
    cols = np.array([[0.1, -0.05], [3.9, 1.0], [RULE_BOUND, -RULE_BOUND], [0.0, 0.0]])
    f = rule_exponent(cols, fmt)
    q = quantise(cols, f, fmt)
    assert np.all(np.abs(q) <= fmt.amax)
    for row, fr, qr in zip(cols, f, q, strict=True):
        m = np.abs(row).max()
        if m == 0:
            assert fr == fmt.f_hi and not qr.any()
            continue
        assert m * 2.0**fr <= fmt.amax < m * 2.0 ** (fr + 1)  # the top octave is used
        np.testing.assert_allclose(qr / 2.0**fr, row, atol=2.0 ** -(fr + 1))


@pytest.mark.parametrize("fmt", FMTS, ids=lambda f: f.name)
def test_tanh_table_edges_symmetry_and_no_rounding_ties(fmt):
    t = fmt.tanh_table
    step = 2.0 ** -(fmt.zfrac - fmt.interp_bits)
    assert t[0] == 0 and t[-1] == fmt.amax and np.all(np.diff(t) >= 0)
    assert t[-2] < fmt.amax  # the last entry is the first saturated one
    for i, v in enumerate(t[:-1]):
        y = math.tanh(i * step) * fmt.scale
        assert abs(y - v) <= 0.5 and abs(abs(y - math.floor(y)) - 0.5) > 1e-6  # no near-tie
    z = np.arange(-fmt.zmax, fmt.zmax + 1, 1 + fmt.zmax // 3000)
    a = tanh_fixed(z, fmt)
    np.testing.assert_array_equal(tanh_fixed(-z, fmt), -a)  # odd: +1 and -1 alike
    assert np.all(np.diff(a) >= 0) and np.abs(a).max() == fmt.amax
    err = np.abs(a / fmt.scale - np.tanh(z / 2.0**fmt.zfrac)).max()
    assert err <= (0.5 if fmt.interp_bits == 0 else 1.8) / fmt.scale + 2.0**-fmt.zfrac
    assert to_zfrac(np.array([10**12, -(10**12)]), 0, fmt).tolist() == [fmt.zmax, -fmt.zmax]
    assert to_zfrac(np.array([3, -3]), -40, fmt).tolist() == [fmt.zmax, -fmt.zmax]


@pytest.mark.parametrize("fmt", FMTS, ids=lambda f: f.name)
def test_observations_quantiser_at_its_edges(fmt):
    s, amax = fmt.scale, fmt.amax
    v = np.array(
        [[1.0, -1.0, 0.5 / s, -0.5 / s, -0.0, 0.0, 1e30, -1e30, np.nan, np.inf, 1e-45, 0.999999]]
    )
    a, bad = observations(v, fmt, "identity")
    assert bad.tolist() == [2]
    assert a[0].tolist() == [amax, -amax, 1, -1, 0, 0, amax, -amax, 0, 0, 0, amax]
    a, bad = observations(v, fmt, "tanh")
    want = [tanh_fixed(np.array(round(math.atanh(0) or 0)), fmt)]  # tanh(0) = 0
    assert a[0, 4] == a[0, 5] == a[0, 8] == a[0, 10] == int(want[0]) == 0
    assert a[0, 6] == amax and a[0, 7] == -amax  # saturated both ways, symmetric
    assert a[0, 0] == -a[0, 1] and abs(a[0, 0] / s - math.tanh(1.0)) <= 1.5 / s
    # float64 values beyond float32 overflow in the cast: they count as non-finite
    a, bad = observations(np.array([[1e300, 3e38]]), fmt, "identity")
    assert bad.tolist() == [1] and a.tolist() == [[0, amax]]


# ---- the Python model: naive reference, batches, closeness to float ------------------


@pytest.mark.parametrize("adt", ["int8", "int16"])
@pytest.mark.parametrize("mw", [1, 2, 3])
def test_numpy_wnchl_equals_the_naive_scalar_definition(adt, mw):
    sizes = (4, 5, 3)
    p = random_policy("wnchl", sizes, mw=mw, seed=mw, scale=2.0)
    fmt = FORMATS[adt]
    obs = np.random.default_rng(7).normal(0, 1.5, (12, 4))
    a0, _ = observations(obs, fmt, "tanh")
    q = {k: v[0] for k, v in neuron_rules(p.rules[None], p.net, fmt).items()}
    want = np.array(naive.fixed_wnchl_run(sizes, q, mw, a0, fmt)) / fmt.scale
    got = run(p.controller(arithmetic="fixed", activation_dtype=adt), obs)
    np.testing.assert_array_equal(got, want.astype(np.float32))


@pytest.mark.parametrize("model", ["wnchl", "nchl", "hl"])
def test_batched_fixed_controllers_equal_single_ones(model):
    pols = [
        random_policy(model, seed=s, w0="uniform" if model != "wnchl" else "zeros")
        for s in range(3)
    ]
    obs = np.random.default_rng(2).normal(0, 1, (15, 3, 6))
    for adt in ("int8", "int16"):
        batch = wnchl.batch_controller(pols, arithmetic="fixed", activation_dtype=adt)
        got = run(batch, obs)
        for i, p in enumerate(pols):
            want = run(p.controller(arithmetic="fixed", activation_dtype=adt), obs[:, i])
            np.testing.assert_array_equal(got[:, i], want)


@pytest.mark.parametrize("model", ["wnchl", "nchl", "hl"])
def test_fixed_controllers_approximate_the_float_model(model):
    p = random_policy(model, sizes=(6, 16, 8, 3), seed=4)
    obs = np.random.default_rng(3).normal(0, 1, (40, 6))
    ref = run(p.controller(np.float64), obs)
    q15 = run(p.controller(arithmetic="fixed", activation_dtype="int16"), obs)
    q7 = run(p.controller(arithmetic="fixed", activation_dtype="int8"), obs)
    assert np.abs(q15 - ref).mean() < 2e-3  # Q15 tracks float closely
    assert np.abs(q7 - ref).mean() < 0.1  # Q7: int8 rules and activations, still the policy
    assert np.abs(q7 - ref).max() > 0  # and it is really quantised
    assert np.all(np.abs(q7 * 128 - np.round(q7 * 128)) == 0)


def test_fixed_arithmetic_needs_integer_activations():
    p = random_policy("wnchl")
    with pytest.raises(WnchlError, match="int8 or int16"):
        p.controller(arithmetic="fixed", activation_dtype="float")
    with pytest.raises(WnchlError, match="unknown arithmetic"):
        p.controller(arithmetic="posit")
    assert p.controller(arithmetic="fixed").activation_dtype == "int8"  # the default
    with pytest.raises(ExportError, match="float32"):
        to_cmodel(p, arithmetic="fixed", dtype="float64")


def test_naming_a_policys_own_arithmetic_keeps_its_activation_storage():
    import dataclasses

    from wnchl.policy import arithmetic_of

    p = random_policy("wnchl")
    trained = dataclasses.replace(p, meta={"arithmetic": "float", "activation_dtype": "int16"})
    assert arithmetic_of(trained) == ("float", "int16")
    # `--arithmetic float` used to mean float storage: another controller than the trained one.
    assert arithmetic_of(trained, "float") == ("float", "int16")
    assert arithmetic_of(trained, "float", "float") == ("float", "float")  # asked for
    assert arithmetic_of(trained, "fixed") == ("fixed", "int8")  # another arithmetic
    fixed16 = dataclasses.replace(p, meta={"arithmetic": "fixed", "activation_dtype": "int16"})
    assert arithmetic_of(fixed16, "fixed") == ("fixed", "int16")
    assert arithmetic_of(fixed16, "float") == ("float", "float")


# ---- C: bit-identical to Python, host and every emulated target ----------------------

CASES = [  # (model, sizes, mw, input activation)
    ("wnchl", (6, 9, 5, 3), 2, "tanh"),
    ("wnchl", (5, 7, 3), 1, "identity"),
    ("wnchl", (4, 6, 2), 5, "tanh"),
    ("nchl", (6, 9, 5, 3), None, "identity"),
    ("hl", (6, 9, 5, 3), None, "tanh"),
]


def nasty_obs(n_in, steps=30, seed=1):
    obs = np.random.default_rng(seed).normal(0, 2, (steps, n_in))
    obs[3, 0], obs[5, 1], obs[6, 0], obs[7, 0], obs[8, 0] = np.nan, 1e30, -np.inf, -0.0, 1e-40
    return obs


@pytest.mark.parametrize("model,sizes,mw,phi", CASES)
@pytest.mark.parametrize("adt", ["int8", "int16"])
def test_c_equals_python_bit_for_bit_on_the_host(model, sizes, mw, phi, adt):
    p = random_policy(
        model,
        sizes,
        mw=mw,
        seed=5,
        scale=2.0,
        input_activation=phi,
        w0="uniform" if model != "wnchl" else "zeros",
    )
    obs = nasty_obs(sizes[0])
    c = c_controller(p, arithmetic="fixed", activation_dtype=adt, name=f"fx_{model}_{mw}_{adt}")
    py = p.controller(arithmetic="fixed", activation_dtype=adt)
    c.reset()
    py.reset()
    for o in obs:
        a_c, a_py = c.step(o), py.step(o)
        assert a_c.tobytes() == a_py.tobytes()
        assert c.last_nonfinite == py.last_nonfinite
    for x, y in zip(c.activations, py.activations, strict=True):  # every layer, not only out
        np.testing.assert_array_equal(x, y)


def test_extreme_rules_and_saturated_inputs_stay_exact_on_the_host():
    # the largest sums: every rule at ±RULE_BOUND or tiny, inputs saturated, wide layers
    sizes, mw = (300, 40, 3), 4
    rng = np.random.default_rng(9)
    rules = RULE_BOUND * rng.choice([-1.0, 1.0], Net(sizes).table_shape("wnchl"))
    rules[::7] *= 1e-6
    p = wnchl.make_policy("wnchl", sizes, rules, mw=mw)
    obs = 1e6 * rng.choice([-1.0, 1.0], (12, sizes[0]))
    for adt in ("int8", "int16"):
        c = c_controller(p, arithmetic="fixed", activation_dtype=adt, name=f"fxbig_{adt}")
        want = run(p.controller(arithmetic="fixed", activation_dtype=adt), obs)
        np.testing.assert_array_equal(run(c, obs), want)


TARGETS = ["cortex-m4", "cortex-m0plus", "atmega328p", "atmega2560"]


def need(name):
    from wnchl import targets as T

    tg = T.get_target(name)
    try:
        T.require(tg)
    except T.TargetError as exc:
        if os.environ.get("WNCHL_REQUIRE_TOOLCHAINS") == "1":
            pytest.fail(f"toolchain required in CI: {exc}")
        pytest.skip(str(exc))
    return tg


@pytest.mark.slow
@pytest.mark.toolchain
@pytest.mark.parametrize("target", TARGETS)
@pytest.mark.parametrize("adt", ["int8", "int16"])
def test_c_equals_python_bit_for_bit_on_every_target(target, adt):
    from wnchl import targets as T

    tg = need(target)
    for model, sizes, mw, phi in CASES[:1] + CASES[3:]:  # every model
        p = random_policy(model, sizes, mw=mw, seed=6, scale=2.0, input_activation=phi)
        obs = nasty_obs(sizes[0], steps=12)
        cm = to_cmodel(p, name=f"tg_{model}", arithmetic="fixed", activation_dtype=adt)
        got = T.run_on_target(cm, tg, obs).actions
        want = run(p.controller(arithmetic="fixed", activation_dtype=adt), obs)
        assert got.tobytes() == want.tobytes(), (target, model, adt)


def test_the_export_carries_the_python_tanh_table_and_integer_rules():
    p = random_policy("wnchl")
    for adt, fmt in FORMATS.items():
        src = to_cmodel(p, arithmetic="fixed", activation_dtype=adt, name="tab")
        from wnchl.codegen.generate import generate

        c = generate(src).source
        body = re.search(r"tab_tanh\[\d+\] WNCHL_ROM = \{(.*?)\};", c, re.S).group(1)
        assert [int(v.rstrip("L")) for v in body.replace("\n", " ").split(",")] == (
            fmt.tanh_table.tolist()
        )
        assert "float" not in c.split("wnchl_kernel_fixed.h")[1].split("int tab_step")[0]


# ---- closed loop: exact on the simulators, and live on the emulated chip -------------


@pytest.mark.slow
@pytest.mark.parametrize("task_name", ["ant-medium", "vsr-worm-high"])
def test_fixed_closed_loop_matches_python_exactly_on_the_simulators(task_name):
    from wnchl.checks.verify import verify

    task = wnchl.make_task(task_name)
    p = random_policy("wnchl", task.sizes, seed=2, eta=task.fixed_eta, task=task_name)
    rep = verify(p, episodes=2, max_steps=80, arithmetic="fixed", name=f"cl_{task_name[:3]}")
    assert rep.passed, rep.to_text()
    assert rep.closed_loop_verdict == "exact"
    for e in rep.episodes:
        assert e.fitness_c == e.fitness_python and e.steps_c == e.steps_python > 0
        assert e.lockstep_unequal_values == 0 and e.closed_loop_matched_steps == e.steps_c


@pytest.mark.slow
@pytest.mark.toolchain
def test_live_simavr_episode_in_the_simulator_loop_matches_python():
    from wnchl.checks.on_target import verify_live

    need("atmega328p")
    task = wnchl.make_task("vsr-worm-high")
    p = random_policy("wnchl", task.sizes, seed=3, eta=task.fixed_eta, task=task.name)
    chk = verify_live(
        p,
        "atmega328p",
        task,
        episodes=1,
        max_steps=120,
        arithmetic="fixed",
        name="live_worm",
        with_size=False,
    )
    assert chk.passed, chk.to_text()
    (e,) = chk.episodes
    assert e.steps_c == e.steps_python == 120  # >= 100 steps with the chip in the loop
    assert e.fitness_c == e.fitness_python and e.max_abs_vs_python == 0
    assert chk.cost_unit == "cycles" and e.cost_median > 1000


def test_live_host_firmware_drives_the_episode_runner():
    from wnchl.targets.live import LiveController

    p = random_policy("wnchl")
    obs = nasty_obs(6, steps=20)
    for arith in ("fixed", "float"):
        cm = to_cmodel(p, name="live_host", arithmetic=arith)
        with LiveController(cm, "host") as chip:
            got = run(chip, obs)
            assert chip.nonfinite_total == 2
        py = p.controller(arithmetic=arith) if arith == "fixed" else p.controller(np.float32)
        want = run(py, obs)
        if arith == "fixed":
            np.testing.assert_array_equal(got, want)
        else:
            assert np.abs(got - want).max() < 1e-5


@pytest.mark.parametrize("arithmetic", ["fixed", "float"])
def test_both_arithmetics_refuse_what_is_not_an_observation_alike(arithmetic) -> None:
    ctrl = random_policy("wnchl").controller(arithmetic=arithmetic)
    ctrl.reset()
    n = ctrl.n_in if hasattr(ctrl, "n_in") else random_policy("wnchl").sizes[0]
    for bad in (["a"] * n, [[1.0, 2.0], [3.0]], np.ones(n) * 1j):  # complex: was dropped
        with pytest.raises(WnchlError, match="real numbers"):
            ctrl.step(bad)
