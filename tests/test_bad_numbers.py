"""One meaning for bad numbers (wnchl.models.bounds), in Python and in the generated C."""

from __future__ import annotations

import json

import numpy as np
import pytest

import wnchl
from wnchl.errors import PolicyFileError, WnchlError
from wnchl.models import NcHL
from wnchl.models.bounds import OBS_BOUND, RULE_BOUND
from wnchl.nets import Net
from wnchl.policy import FORMAT, VERSION

SIZES = (4, 6, 3)
MODELS = [("hl", None), ("nchl", None), ("wnchl", 2), ("wnchl", 20)]


def policy(model: str, mw, seed: int = 0, **kw):
    rng = np.random.default_rng(seed)
    rules = rng.uniform(-1, 1, Net(SIZES).table_shape(model))
    return wnchl.make_policy(model, SIZES, rules, mw=mw, eta=0.1, **kw)


def drive(ctrl, obs):
    ctrl.reset()
    return np.stack([ctrl.step(o) for o in obs])


def bad_stream(rng: np.random.Generator, steps: int, shape: tuple[int, ...]) -> np.ndarray:
    obs = rng.normal(0, 1, (steps, *shape))
    flat = obs.reshape(steps, -1)
    for t, i, v in ((3, 0, np.nan), (3, 2, np.inf), (7, 1, -np.inf), (12, 3, np.nan)):
        flat[t, i % flat.shape[1]] = v
    return obs


@pytest.mark.parametrize("dtype", ["float64", "float32"])
@pytest.mark.parametrize("model,mw", MODELS)
def test_nonfinite_observations_are_zero_and_counted(model: str, mw, dtype: str) -> None:
    rng = np.random.default_rng(1)
    p = policy(model, mw)
    obs = bad_stream(rng, 20, (SIZES[0],))
    clean = np.where(np.isfinite(obs), obs, 0.0)
    ctrl = p.controller(np.dtype(dtype))
    got = drive(ctrl, obs)
    assert np.all(np.isfinite(got))
    np.testing.assert_array_equal(got, drive(p.controller(np.dtype(dtype)), clean))
    ctrl.reset()
    counts = []
    for o in obs:
        ctrl.step(o)
        counts.append(ctrl.last_nonfinite)
    assert counts == [int(np.count_nonzero(~np.isfinite(o))) for o in obs]
    assert ctrl.nonfinite_total == 4
    ctrl.reset()
    assert ctrl.nonfinite_total == 0 and ctrl.last_nonfinite == 0


@pytest.mark.parametrize("model,mw", MODELS)
def test_a_batch_counts_bad_observations_per_member(model: str, mw) -> None:
    rng = np.random.default_rng(2)
    batch = wnchl.batch_controller([policy(model, mw, seed=s) for s in range(3)])
    obs = bad_stream(rng, 20, (3, SIZES[0]))
    clean = np.where(np.isfinite(obs), obs, 0.0)
    got = drive(batch, obs)
    np.testing.assert_array_equal(got, drive(batch, clean))
    batch.reset()
    for o in obs:
        batch.step(o)
    want = np.count_nonzero(~np.isfinite(obs), axis=(0, 2))
    np.testing.assert_array_equal(batch.nonfinite_total, want)
    assert want.sum() == 4


def test_values_beyond_float32_count_as_nonfinite() -> None:
    p = policy("nchl", None)
    ctrl = p.controller(np.float32)
    ctrl.reset()
    with np.errstate(all="raise"):  # no overflow warning escapes either
        ctrl.step(np.array([1e39, 0.5, -1e300, 0.0]))
    assert ctrl.last_nonfinite == 2


@pytest.mark.parametrize("dtype,huge", [("float64", 1e308), ("float32", 3e38)])
@pytest.mark.parametrize("model,mw", MODELS)
def test_huge_identity_inputs_are_clamped(model: str, mw, dtype: str, huge: float) -> None:
    # Unclamped, one such value sends the plastic state to inf and every later action to NaN.
    rng = np.random.default_rng(3)
    p = policy(model, mw, input_activation="identity")
    obs = rng.normal(0, 1, (15, SIZES[0])).astype(dtype)
    obs[2, 1], obs[5, 0], obs[6, 3] = huge, -huge, 2 * OBS_BOUND
    got = drive(p.controller(np.dtype(dtype)), obs)
    assert np.all(np.isfinite(got))
    clamped = np.clip(obs, -OBS_BOUND, OBS_BOUND)
    np.testing.assert_array_equal(got, drive(p.controller(np.dtype(dtype)), clamped))
    assert np.max(np.abs(got - drive(p.controller(np.dtype(dtype)), obs.clip(-1, 1)))) > 0


@pytest.mark.parametrize("value", [np.nan, np.inf, -np.inf, 1.5 * RULE_BOUND, 1e30])
def test_bad_rules_are_refused_with_the_first_bad_entry(tmp_path, value: float) -> None:
    rules = np.zeros((Net(SIZES).n_neurons, 5))
    rules[5, 3] = value
    rules[8, 1] = value
    with pytest.raises(WnchlError, match=r"2 .*\(first: row 5, column C, value"):
        wnchl.make_policy("nchl", SIZES, rules)
    with pytest.raises(WnchlError, match=r"first: row 5, column C"):
        NcHL(SIZES, rules)  # direct construction is checked too
    good = wnchl.make_policy("nchl", SIZES, np.zeros_like(rules))
    with pytest.raises(WnchlError, match=r"first: controller 1, row 5, column C"):
        NcHL(SIZES, np.stack([good.rules, rules]), batched=True)
    # save refuses a policy that was built around make_policy, and writes nothing
    object.__setattr__(good, "rules", rules)
    with pytest.raises(WnchlError, match=r"first: row 5, column C"):
        good.save(tmp_path / "bad.policy")
    assert not (tmp_path / "bad.policy").exists()
    # a file carrying them is an inconsistent policy file naming the entry
    meta = {"format": FORMAT, "version": VERSION, "model": "nchl", "sizes": list(SIZES)}
    blob = np.frombuffer(json.dumps(meta).encode(), dtype=np.uint8)
    np.savez(tmp_path / "f.npz", rules=rules, meta=blob)
    with pytest.raises(PolicyFileError, match=r"inconsistent policy file .*row 5, column C"):
        wnchl.load_policy(tmp_path / "f.npz")


def test_rules_at_the_bound_are_accepted_and_stay_finite_in_float32() -> None:
    # The worst case the bounds allow: every rule at ±RULE_BOUND, inputs at ±OBS_BOUND.
    rng = np.random.default_rng(4)
    for model, mw in MODELS:
        shape = Net(SIZES).table_shape(model)
        rules = RULE_BOUND * rng.choice([-1.0, 1.0], size=shape)
        p = wnchl.make_policy(model, SIZES, rules, mw=mw, input_activation="identity")
        obs = OBS_BOUND * rng.choice([-1.0, 1.0], size=(200, SIZES[0]))
        assert np.all(np.isfinite(drive(p.controller(np.float32), obs)))


@pytest.mark.parametrize("dtype", ["float64", "float32"])
@pytest.mark.parametrize("model,mw", [("nchl", None), ("wnchl", 3)])
def test_python_and_c_agree_on_nonfinite_observations(model: str, mw, dtype: str) -> None:
    # What `wnchl verify` relies on: the same actions and the same counts, step by step.
    from wnchl.export import c_controller

    rng = np.random.default_rng(5)
    p = policy(model, mw)
    c = c_controller(p, dtype=dtype, name=f"bad_{model}_{dtype}")
    py = p.controller(np.dtype(dtype))
    obs = bad_stream(rng, 25, (SIZES[0],))
    c.reset()
    py.reset()
    tol = 1e-12 if dtype == "float64" else 1e-5
    for o in obs:
        a_c, a_py = c.step(o), py.step(o)
        assert np.all(np.isfinite(a_py))
        assert np.max(np.abs(a_c - a_py)) <= tol
        assert c.last_nonfinite == py.last_nonfinite
    assert c.nonfinite_total == py.nonfinite_total == 4


@pytest.mark.parametrize("dtype,huge", [("float64", 1e308), ("float32", 3e38)])
def test_python_and_c_agree_on_huge_identity_inputs(dtype: str, huge: float) -> None:
    from wnchl.export import c_controller

    rng = np.random.default_rng(6)
    p = policy("wnchl", 3, input_activation="identity")
    c = c_controller(p, dtype=dtype, name=f"huge_{dtype}")
    py = p.controller(np.dtype(dtype))
    obs = rng.normal(0, 1, (12, SIZES[0])).astype(dtype)
    obs[2, 1] = huge
    c.reset()
    py.reset()
    tol = 1e-12 if dtype == "float64" else 1e-5
    for o in obs:
        assert np.max(np.abs(c.step(o) - py.step(o))) <= tol


# ---- the C runtime does the same, under AddressSanitizer / UBSan ---------------------


def _asan_driver(cm):
    """The stdin/stdout test driver of an export, built with the sanitizers (or None)."""
    import subprocess

    from wnchl.codegen.generate import generate, render_driver

    from wnchl.cbridge import SANITIZE, STRICT, build

    try:
        build(
            {"t.c": "int main(void){return 0;}\n"}, ["t.c"], kind="exe", output="t", flags=SANITIZE
        )
    except WnchlError:
        return None
    files = dict(generate(cm).files)
    files["driver.c"] = render_driver(cm)
    exe = build(
        files, [f"{cm.name}.c", "driver.c"], kind="exe", output="driver", flags=SANITIZE + STRICT
    )

    def run(obs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        real = np.float32 if cm.dtype == "float32" else np.float64
        with np.errstate(over="ignore"):
            x = np.ascontiguousarray(obs, dtype=real)
        t = len(x)
        res = subprocess.run(
            [str(exe)], input=np.uint32(t).tobytes() + x.tobytes(), capture_output=True, check=False
        )
        assert res.returncode == 0, res.stderr.decode()[-3000:]  # a sanitizer report fails
        n = t * SIZES[-1] * x.itemsize
        acts = np.frombuffer(res.stdout[:n], dtype=real).reshape(t, SIZES[-1])
        return acts, np.frombuffer(res.stdout[n:], dtype=np.int32)

    return run


def nasty_stream(rng: np.random.Generator, steps: int, huge: float, tiny: float) -> np.ndarray:
    """Finite noise with NaN, ±inf, ±huge (1e308 / 3e38), denormals, -0 and zeros."""
    obs = rng.normal(0, 2, (steps, SIZES[0]))
    specials = [np.nan, np.inf, -np.inf, huge, -huge, tiny, -tiny, -0.0, 0.0, 5.0, -5.0]
    for k, v in enumerate(specials):
        obs[2 + 2 * k, k % SIZES[0]] = v
    obs[-3] = huge  # a whole observation of huge values
    obs[-2] = np.nan
    return obs


CONFIGS = [  # (model, mw, dtype, activation dtype, input activation, arithmetic)
    ("wnchl", 3, "float64", "float", "identity", "float"),
    ("wnchl", 3, "float32", "int8", "identity", "float"),
    ("nchl", None, "float32", "int16", "tanh", "float"),
    ("hl", None, "float64", "int8", "identity", "float"),
    ("nchl", None, "float64", "float", "identity", "float"),
    ("wnchl", 2, "float32", "int8", "identity", "fixed"),
    ("wnchl", 2, "float32", "int16", "tanh", "fixed"),
    ("nchl", None, "float32", "int8", "identity", "fixed"),
    ("hl", None, "float32", "int16", "identity", "fixed"),
]


@pytest.mark.slow
@pytest.mark.parametrize("model,mw,dtype,adt,phi,arith", CONFIGS)
def test_c_and_python_agree_on_bad_number_streams_under_sanitizers(
    model, mw, dtype, adt, phi, arith
) -> None:
    from wnchl.export import to_cmodel

    p = policy(model, mw, seed=3, input_activation=phi)
    name = f"bad_{model}_{dtype[-2:]}_{adt}_{phi[:2]}_{arith}"
    cm = to_cmodel(p, name=name, dtype=dtype, activation_dtype=adt, arithmetic=arith)
    run = _asan_driver(cm)
    if run is None:
        pytest.skip("the C compiler has no -fsanitize=address,undefined runtime")
    huge, tiny = (1e308, 5e-324) if dtype == "float64" else (3e38, 1e-45)
    obs = nasty_stream(np.random.default_rng(4), 40, huge, tiny)
    acts, codes = run(obs)
    if arith == "fixed":
        py = p.controller(arithmetic="fixed", activation_dtype=adt)
    else:
        py = p.controller(np.dtype(dtype), activation_dtype=adt)
    py.reset()
    want, counts = [], []
    for o in obs:
        want.append(py.step(o))
        counts.append(py.last_nonfinite)
    want = np.array(want)
    assert np.all(np.isfinite(acts)) and np.all(np.abs(acts) <= 1)
    assert codes.tolist() == counts  # the same values are counted as non-finite
    assert counts[-3] == (SIZES[0] if dtype == "float32" and huge > 3.4e38 else 0)
    if arith == "fixed":
        np.testing.assert_array_equal(acts, want)  # the same integers
    else:
        tol = 1e-9 if dtype == "float64" else (4 * 2.0**-7 if adt == "int8" else 1e-4)
        assert np.abs(acts.astype(float) - want).max() <= tol


def test_rules_beyond_the_bound_are_refused_by_the_export_too() -> None:
    from wnchl.export import ExportError, to_cmodel

    p = policy("wnchl", 2)
    rules = np.array(p.rules)
    rules[4, 2] *= 1e30
    bad = type(p)(**{**p.__dict__, "rules": rules})  # a Policy built around make_policy
    for arith in ("float", "fixed"):
        with pytest.raises(ExportError, match=r"rule value.*row 4, column B.*refusing to export"):
            to_cmodel(bad, arithmetic=arith)
