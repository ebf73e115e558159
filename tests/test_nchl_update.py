"""The single NcHL controller's plastic update (wnchl/models/nchl_update.py): the compiled
export loop, generic and with constant sizes, and its numpy form give the same bits."""

from __future__ import annotations

import shutil

import numpy as np
import pytest
from naive import NaiveNcHL

import wnchl
from wnchl import cbridge
from wnchl.models import nchl_update
from wnchl.models.nchl import NcHL
from wnchl.nets import Net


def _net(sizes: tuple[int, ...], dtype, seed: int):
    rng = np.random.default_rng(seed)
    n = sum(sizes)
    rules = tuple(
        np.ascontiguousarray(rng.uniform(-1, 1, n) * (0.1 if k == 0 else 1), dtype=dtype)
        for k in range(5)
    )
    ws = [
        rng.uniform(-0.1, 0.1, (a, b)).astype(dtype) for a, b in zip(sizes, sizes[1:], strict=False)
    ]
    return rng, rules, ws, Net(sizes).neuron_offsets


# Odd widths reach the 2-row loop's remainder row; every net runs the generic function
# (sizes at run time) and the build with its sizes constant, which 28-128-64-8 gets by
# default (SPECIALISE_FROM).
@pytest.mark.parametrize("sizes", [(3, 5, 2), (7, 9, 4, 1), (28, 128, 64, 8)])
@pytest.mark.parametrize("dtype", [np.float64, np.float32])
def test_compiled_and_numpy_updates_give_the_same_bits(sizes, dtype) -> None:
    rng, rules, ws, off = _net(sizes, dtype, seed=len(sizes))
    runs = {
        "numpy": nchl_update.NetUpdate([w.copy() for w in ws], rules, off, compiled=False),
        "generic": nchl_update.NetUpdate([w.copy() for w in ws], rules, off, specialise=False),
        "constant sizes": nchl_update.NetUpdate(
            [w.copy() for w in ws], rules, off, specialise=True
        ),
        "default": nchl_update.NetUpdate([w.copy() for w in ws], rules, off),
    }
    assert [u.compiled for u in runs.values()] == [False, True, True, True]
    assert (runs["default"]._c[1][0][2] == ()) == (sizes == (28, 128, 64, 8))
    for t in range(30):
        act = rng.uniform(-1, 1, sum(sizes)).astype(dtype)
        if t % 3 == 0:  # Q7-rounded values, as int8 stored activations give
            act = (np.round(act * 128) / 128).astype(dtype)
        for up in runs.values():
            up(act)
    want = runs["numpy"].ws
    assert all(
        a.dtype == dtype and not np.array_equal(a, w0) for a, w0 in zip(want, ws, strict=True)
    )
    for name, up in runs.items():
        assert [w.tobytes() for w in up.ws] == [w.tobytes() for w in want], name


def test_the_numpy_form_is_the_rule() -> None:
    # One synapse by hand: Δw = ½(η_i + η_j)(A_i p + B_j q + C_i C_j p q + D_i D_j).
    rules = tuple(
        np.array(v, dtype=np.float64)
        for v in ([0.2, -0.4], [0.5, 9.0], [9.0, 0.3], [0.7, -1.1], [0.25, 2.0])
    )
    w = np.zeros((1, 1))
    act = np.array([0.6, -0.8])
    nchl_update.NetUpdate([w], rules, (0, 1, 2), compiled=False)(act)
    p, q = 0.6, -0.8
    want = 0.5 * (0.2 - 0.4) * (0.5 * p + 0.3 * q + 0.7 * -1.1 * p * q + 0.25 * 2.0)
    assert w[0, 0] == pytest.approx(want, rel=1e-15)


@pytest.mark.parametrize("activation_dtype", ["float", "int8"])
def test_a_single_controller_steps_alike_with_and_without_the_compiler(
    monkeypatch, activation_dtype
) -> None:
    rng = np.random.default_rng(5)
    sizes = (28, 128, 64, 8)
    policy = wnchl.make_policy("nchl", sizes, rng.uniform(-1, 1, Net(sizes).table_shape("nchl")))
    obs = rng.normal(size=(40, 28))

    def run() -> tuple[bytes, bytes]:
        ctrl = policy.controller(activation_dtype=activation_dtype)
        ctrl.reset()
        out = [ctrl.step(o) for o in obs]
        return np.array(out).tobytes(), b"".join(w.tobytes() for w in ctrl.weights)

    if shutil.which("cc") or shutil.which("gcc"):  # else both runs are numpy's
        assert nchl_update.load() is not None
    compiled = run()
    monkeypatch.setenv("WNCHL_NCHL_KERNEL", "0")
    assert nchl_update.load() is None
    assert run() == compiled


def test_no_compiler_falls_back_to_the_numpy_form(monkeypatch) -> None:
    def no_compiler(*args, **kwargs):
        raise cbridge.BuildError("no C compiler")

    monkeypatch.setattr(cbridge, "build", no_compiler)
    nchl_update._load.cache_clear()
    try:
        sizes = (4, 6, 2)
        rules = np.random.default_rng(0).uniform(-1, 1, Net(sizes).table_shape("nchl"))
        ctrl = NcHL(sizes, rules)
        assert not ctrl._update.compiled
        ctrl.reset()
        ref = NaiveNcHL(sizes, rules, w0=[w.copy() for w in ctrl.weights])
        ref.reset()
        for o in np.random.default_rng(1).normal(size=(20, 4)):
            np.testing.assert_allclose(ctrl.step(o), ref.step(o), rtol=1e-12, atol=1e-14)
    finally:
        nchl_update._load.cache_clear()


def test_a_kernel_that_cannot_be_built_or_loaded_is_a_note_and_numpy(monkeypatch, capsys) -> None:
    # An unwritable compile cache (a read-only HOME) raised OSError out of every NcHL
    # controller; numpy gives the same bits.
    sizes = (4, 6, 2)
    rules = np.random.default_rng(0).uniform(-1, 1, Net(sizes).table_shape("nchl"))
    obs = np.random.default_rng(1).normal(size=(20, 4))

    def run() -> bytes:
        ctrl = NcHL(sizes, rules)
        ctrl.reset()
        return np.array([ctrl.step(o) for o in obs]).tobytes()

    want = run()

    def unwritable(*args, **kwargs):
        raise PermissionError(13, "Permission denied", "/home/ro/.cache/wnchl")

    monkeypatch.setattr(cbridge, "build", unwritable)
    nchl_update._load.cache_clear()
    try:
        assert run() == want
        assert "NcHL update kernel is not available here" in capsys.readouterr().err
    finally:
        nchl_update._load.cache_clear()


@pytest.mark.parametrize("dtype", ["float64", "float32"])
def test_python_updates_the_weights_exactly_as_the_exported_c(dtype) -> None:
    # The export steps from W0 and keeps its own W1; a second export is given W1 as Python
    # computes it from the first one's activations. Both then step from "their" W1: every
    # activation equal bit for bit means both W1 are the same.
    from wnchl.cbridge import load_library
    from wnchl.export import to_cmodel

    rng = np.random.default_rng(3)
    sizes = (5, 7, 3)  # odd widths: both loops of the export's update
    net = Net(sizes)
    policy = wnchl.make_policy("nchl", sizes, rng.uniform(-1, 1, net.table_shape("nchl")))
    lib = load_library(to_cmodel(policy, name=f"upd_{dtype}", dtype=dtype))
    real = np.float64 if dtype == "float64" else np.float32
    w0 = [rng.uniform(-1, 1, (a, b)).astype(real) for a, b in zip(sizes, sizes[1:], strict=False)]
    obs = rng.normal(size=(2, 5)).astype(real)
    first, second = lib.controller(), lib.controller()
    first.load_state(np.concatenate([w.ravel() for w in w0]))
    first.step(obs[0])
    acts = np.concatenate(first.activations).astype(real)
    rules = tuple(np.ascontiguousarray(policy.rules[:, k], dtype=real) for k in range(5))
    w1 = [w.copy() for w in w0]
    nchl_update.NetUpdate(w1, rules, net.neuron_offsets)(acts)
    second.load_state(np.concatenate([w.ravel() for w in w1]))
    first.step(obs[1])
    second.step(obs[1])
    got, want = np.concatenate(second.activations), np.concatenate(first.activations)
    assert got.tobytes() == want.tobytes()
    w1[1][0, 0] *= real(1 + 64 * np.finfo(real).eps)  # a few ulps off: the check tells
    third = lib.controller()
    third.load_state(np.concatenate([w.ravel() for w in w1]))
    third.step(obs[1])
    assert np.concatenate(third.activations).tobytes() != want.tobytes()
