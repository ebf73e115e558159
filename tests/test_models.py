"""The three controllers against naive loops, against each other, batched, float32."""

from __future__ import annotations

import numpy as np
import pytest
from naive import DenseWNcHL, NaiveHL, NaiveNcHL, NaiveWNcHL

import wnchl
from wnchl.models import wnchl as wnchl_form
from wnchl.models.nchl import initial_weights
from wnchl.models.wnchl import SLOT_CACHE_MAX_MW
from wnchl.nets import Net


def random_net(rng: np.random.Generator) -> tuple[int, ...]:
    depth = int(rng.integers(2, 5))
    return tuple(int(x) for x in rng.integers(1, 7, size=depth))


def drive(ctrl, obs_seq: np.ndarray) -> np.ndarray:
    ctrl.reset()
    return np.stack([ctrl.step(o) for o in obs_seq])


@pytest.mark.parametrize("mw", [1, 2, 5])
@pytest.mark.parametrize("case", range(3))
def test_wnchl_matches_naive_weight_rebuild(mw: int, case: int) -> None:
    rng = np.random.default_rng(100 * mw + case)
    sizes = random_net(rng)
    rules = rng.uniform(-1, 1, (Net(sizes).n_neurons, 5))
    obs = rng.normal(0, 2, (200, sizes[0]))
    fast = drive(wnchl.make_policy("wnchl", sizes, rules, mw=mw).controller(), obs)
    slow = drive(NaiveWNcHL(sizes, rules, mw), obs)
    assert np.max(np.abs(fast - slow)) < 1e-10


def test_dense_reference_matches_the_loop_reference() -> None:
    rng = np.random.default_rng(13)
    sizes = (3, 4, 2)
    rules = rng.uniform(-1, 1, (Net(sizes).n_neurons, 5))
    obs = rng.normal(0, 2, (30, 3))
    dense = drive(DenseWNcHL(sizes, rules, 4, input_activation="identity"), obs)
    loops = drive(NaiveWNcHL(sizes, rules, 4, input_activation="identity"), obs)
    assert np.max(np.abs(dense - loops)) < 1e-12


# Every evaluation (slot caches for small single windows, compact caches for mid-sized
# ones, window sums for batches and single windows too big for compact caches), the
# switches between them, and windows far longer than any cache.
WINDOWS = sorted({1, 2, 3, 8, SLOT_CACHE_MAX_MW, SLOT_CACHE_MAX_MW + 1, 33, 100, 1000})


@pytest.mark.parametrize("mw", WINDOWS)
def test_wnchl_matches_the_dense_rebuild_for_every_window(mw: int, monkeypatch) -> None:
    rng = np.random.default_rng(1000 + mw)
    sizes = (4, 6, 5, 3)
    n = Net(sizes).n_neurons
    # η ~ 1/M_w keeps the window's summed weights O(1), so actions stay off saturation.
    rules = rng.uniform(-1, 1, (n, 5)) * [2.0 / mw, 1, 1, 1, 1]
    steps = 1100 if mw == 1000 else mw + 60  # the ring wraps in every case
    obs = rng.normal(0, 2, (steps, sizes[0]))
    ref = drive(DenseWNcHL(sizes, rules, mw), obs)
    assert 0.05 < np.std(ref) and np.max(np.abs(ref)) < 0.999  # a meaningful comparison
    ctrl = wnchl.make_policy("wnchl", sizes, rules, mw=mw).controller()
    assert ctrl.form == ("slot caches" if mw <= SLOT_CACHE_MAX_MW else "compact caches")
    assert np.max(np.abs(drive(ctrl, obs) - ref)) < 1e-10
    if mw > SLOT_CACHE_MAX_MW:  # the window sums of a single controller (big nets)
        monkeypatch.setattr(wnchl_form, "COMPACT_CACHE_MAX_BYTES", 0)
        ctrl = wnchl.make_policy("wnchl", sizes, rules, mw=mw).controller()
        assert ctrl.form == "window"
        assert np.max(np.abs(drive(ctrl, obs) - ref)) < 1e-10
    others = [rng.uniform(-1, 1, (n, 5)) for _ in range(2)]
    batch = wnchl.batch_controller(
        [wnchl.make_policy("wnchl", sizes, r, mw=mw) for r in (others[0], rules, others[1])]
    )
    assert batch.form == "window"
    batch.reset()
    obs3 = np.stack([rng.normal(0, 2, obs.shape), obs, rng.normal(0, 2, obs.shape)], axis=1)
    out = np.stack([batch.step(o) for o in obs3])
    assert np.max(np.abs(out[:, 1] - ref)) < 1e-10
    if mw > 1:  # one slot fewer must show: the comparison can fail
        shorter = wnchl.make_policy("wnchl", sizes, rules, mw=mw - 1).controller()
        assert np.max(np.abs(drive(shorter, obs) - ref)) > 1e-8


def test_forms_follow_the_window_length_and_the_cache_memory() -> None:
    ant_high = Net((28, 256, 128, 8))
    mws = (1, 10, 11, 97, 2605, 2606, 10000)
    forms = [wnchl_form.choose_form(ant_high, mw, False, 8) for mw in mws]
    assert forms == ["slot caches"] * 2 + ["compact caches"] * 3 + ["window"] * 2
    assert wnchl_form.compact_cache_bytes(ant_high, 2605, 8) <= wnchl_form.COMPACT_CACHE_MAX_BYTES
    assert wnchl_form.choose_form(ant_high, 5000, False, 4) == "compact caches"  # float32
    assert wnchl_form.choose_form(ant_high, 97, True, 8) == "window"  # batches


@pytest.mark.parametrize("mw,steps", [(50, 20), (1000, 300)])
def test_wnchl_window_longer_than_the_episode_is_nchl_from_zero(mw: int, steps: int) -> None:
    rng = np.random.default_rng(mw)
    sizes = (5, 7, 3)
    rules = rng.uniform(-1, 1, (Net(sizes).n_neurons, 5)) * [4.0 / steps, 1, 1, 1, 1]
    obs = rng.normal(0, 1, (steps, 5))
    a = drive(wnchl.make_policy("wnchl", sizes, rules, mw=mw).controller(), obs)
    b = drive(wnchl.make_policy("nchl", sizes, rules, w0="zeros").controller(), obs)
    assert np.std(b) > 0.05
    assert np.max(np.abs(a - b)) < 1e-10
    ref = drive(DenseWNcHL(sizes, rules, mw), obs)
    assert np.max(np.abs(a - ref)) < 1e-10


@pytest.mark.parametrize("activation", ["tanh", "identity"])
def test_nchl_matches_naive_loops(activation: str) -> None:
    rng = np.random.default_rng(7)
    sizes = (4, 6, 5, 3)
    rules = rng.uniform(-1, 1, (Net(sizes).n_neurons, 5))
    obs = rng.normal(0, 1, (60, sizes[0]))
    policy = wnchl.make_policy(
        "nchl", sizes, rules, w0="uniform", seed=3, input_activation=activation
    )
    w0 = initial_weights(sizes, "uniform", 3)
    fast = drive(policy.controller(), obs)
    slow = drive(NaiveNcHL(sizes, rules, w0=w0, input_activation=activation), obs)
    assert np.max(np.abs(fast - slow)) < 1e-10


def test_hl_matches_naive_loops() -> None:
    rng = np.random.default_rng(8)
    sizes = (3, 5, 2)
    rules = rng.uniform(-1, 1, (Net(sizes).n_synapses, 5))
    obs = rng.normal(0, 1, (60, 3))
    fast = drive(wnchl.make_policy("hl", sizes, rules).controller(), obs)
    slow = drive(NaiveHL(sizes, rules), obs)
    assert np.max(np.abs(fast - slow)) < 1e-10


def test_wnchl_with_long_window_equals_nchl_from_zero() -> None:
    rng = np.random.default_rng(1)
    sizes = (6, 9, 4)
    rules = rng.uniform(-1, 1, (Net(sizes).n_neurons, 5))
    steps = 40
    obs = rng.normal(0, 1, (steps, 6))
    a = drive(wnchl.make_policy("wnchl", sizes, rules, mw=steps).controller(), obs)
    b = drive(wnchl.make_policy("nchl", sizes, rules, w0="zeros").controller(), obs)
    assert np.max(np.abs(a - b)) < 1e-10
    # A short window forgets, so it must differ: the test above can fail.
    c = drive(wnchl.make_policy("wnchl", sizes, rules, mw=2).controller(), obs)
    assert np.max(np.abs(c - b)) > 1e-3


def test_nchl_with_zero_eta_keeps_its_weights() -> None:
    rng = np.random.default_rng(2)
    sizes = (5, 8, 3)
    rules = rng.uniform(-1, 1, (Net(sizes).n_neurons, 5))
    ctrl = wnchl.make_policy("nchl", sizes, rules, eta=0.0, w0="uniform", seed=5).controller()
    before = [w.copy() for w in ctrl.weights]
    for o in rng.normal(size=(50, 5)):
        ctrl.step(o)
    for w, w0 in zip(ctrl.weights, before, strict=True):
        np.testing.assert_array_equal(w, w0)


def test_uniform_rules_make_nchl_equal_hl_with_squared_c_and_d() -> None:
    rng = np.random.default_rng(3)
    sizes = (4, 7, 3)
    net = Net(sizes)
    eta, a, b, c, d = 0.3, 0.7, -0.4, 0.9, -0.6
    n_rules = np.tile([eta, a, b, c, d], (net.n_neurons, 1))
    h_rules = np.tile([eta, a, b, c * c, d * d], (net.n_synapses, 1))
    obs = rng.normal(size=(80, 4))
    x = drive(wnchl.make_policy("nchl", sizes, n_rules).controller(), obs)
    y = drive(wnchl.make_policy("hl", sizes, h_rules).controller(), obs)
    assert np.max(np.abs(x - y)) < 1e-12


@pytest.mark.parametrize("model", ["hl", "nchl", "wnchl"])
def test_batched_equals_single(model: str) -> None:
    rng = np.random.default_rng(4)
    sizes = (5, 6, 3)
    shape = Net(sizes).table_shape(model)
    mw = 3 if model == "wnchl" else None
    policies = [
        wnchl.make_policy(model, sizes, rng.uniform(-1, 1, shape), mw=mw, w0="zeros")
        for _ in range(6)
    ]
    obs = rng.normal(size=(30, 6, 5))
    batch = wnchl.batch_controller(policies)
    batch.reset()
    out = np.stack([batch.step(o) for o in obs])  # (T, P, n_out)
    for k, p in enumerate(policies):
        single = drive(p.controller(), obs[:, k])
        assert np.max(np.abs(out[:, k] - single)) < 1e-12


@pytest.mark.parametrize("dtype", ["float64", "float32"])
@pytest.mark.parametrize("model,mw", [("hl", None), ("nchl", None), ("wnchl", 3), ("wnchl", 40)])
def test_a_batch_member_is_bitwise_independent_of_the_batch(model: str, mw, dtype: str) -> None:
    # What lets training step several genomes as one batch: the same policy gives bitwise
    # the same actions whatever the batch size, its position and the other members.
    rng = np.random.default_rng(14)
    # NcHL: 30 steps cross several folds of the deferred updates (in C member by member;
    # without a compiler, a 130 x 130 layer by per-controller gemm, the small ones by a
    # batched product).
    sizes = (3, 130, 130, 2) if model == "nchl" else (4, 9, 6, 3)
    shape = Net(sizes).table_shape(model)

    def policy(scale: float = 1.0):
        return wnchl.make_policy(model, sizes, rng.uniform(-1, 1, shape) * scale, mw=mw, eta=0.05)

    mine = policy()
    steps = 30
    obs = rng.normal(0, 1, (steps, sizes[0]))
    runs = []
    for n_before, n_after in ((0, 0), (0, 1), (2, 0), (3, 3)):
        members = [policy(3.0) for _ in range(n_before)] + [mine]
        members += [policy(0.1) for _ in range(n_after)]
        batch = wnchl.batch_controller(members, np.dtype(dtype))
        batch.reset()
        all_obs = rng.normal(0, 5, (steps, len(members), sizes[0]))
        all_obs[:, n_before] = obs
        runs.append(np.stack([batch.step(o)[n_before] for o in all_obs]))
    assert np.std(runs[0]) > 1e-3
    for r in runs[1:]:
        np.testing.assert_array_equal(r, runs[0])


@pytest.mark.parametrize("model", ["nchl", "wnchl"])
def test_float32_tracks_float64(model: str) -> None:
    # Every activation is a tanh output in [-1, 1] and every rule value is in [-1, 1],
    # so one weight increment is at most ½·2·(1+1+1+1) = 4 in size and carries a relative
    # rounding error of a few float32 ulps (~1e-7). With η = 0.1 and a small window the
    # accumulated weights stay O(1); tanh is 1-Lipschitz, so the action error over 100
    # steps stays within ~100 steps × few ulps × fan-in ≈ 1e-4. We test 1e-3 over 100 steps.
    rng = np.random.default_rng(5)
    sizes = (8, 16, 4)
    rules = rng.uniform(-1, 1, (Net(sizes).n_neurons, 5))
    mw = 2 if model == "wnchl" else None
    policy = wnchl.make_policy(model, sizes, rules, mw=mw, eta=0.1)
    obs = rng.normal(size=(100, 8))
    a64 = drive(policy.controller(np.float64), obs)
    a32 = drive(policy.controller(np.float32), obs)
    assert a32.dtype == np.float32
    assert np.max(np.abs(a64 - a32)) < 1e-3


def test_activations_and_preactivations_are_exposed() -> None:
    rng = np.random.default_rng(6)
    sizes = (3, 4, 2)
    ctrl = wnchl.make_policy("wnchl", sizes, rng.uniform(-1, 1, (9, 5)), mw=2).controller()
    ctrl.reset()
    ctrl.step(rng.normal(size=3))
    obs = rng.normal(size=3)
    act = ctrl.step(obs)
    np.testing.assert_allclose(ctrl.activations[0], np.tanh(obs))
    np.testing.assert_allclose(ctrl.activations[-1], act)
    assert ctrl.preactivations[0] is None
    np.testing.assert_allclose(np.tanh(ctrl.preactivations[2]), act)


def test_first_wnchl_step_has_zero_weights() -> None:
    ctrl = wnchl.make_policy("wnchl", (3, 2), np.ones((5, 5)), mw=2).controller()
    ctrl.reset()
    np.testing.assert_array_equal(ctrl.step(np.ones(3)), np.zeros(2))
    assert np.all(ctrl.step(np.ones(3)) != 0)


def test_reset_restarts_the_episode() -> None:
    rng = np.random.default_rng(9)
    sizes = (4, 5, 2)
    for model, mw in (("nchl", None), ("wnchl", 3), ("hl", None)):
        shape = Net(sizes).table_shape(model)
        ctrl = wnchl.make_policy(model, sizes, rng.uniform(-1, 1, shape), mw=mw).controller()
        obs = rng.normal(size=(20, 4))
        np.testing.assert_array_equal(drive(ctrl, obs), drive(ctrl, obs))


@pytest.mark.parametrize("model,mw", [("hl", None), ("nchl", None), ("wnchl", 3)])
def test_reset_restarts_a_batch(model: str, mw) -> None:
    # 13 steps: the batched NcHL stops between two folds of its deferred updates.
    rng = np.random.default_rng(15)
    sizes = (4, 5, 2)
    shape = Net(sizes).table_shape(model)
    batch = wnchl.batch_controller(
        [wnchl.make_policy(model, sizes, rng.uniform(-1, 1, shape), mw=mw) for _ in range(3)]
    )
    obs = rng.normal(size=(13, 3, 4))
    np.testing.assert_array_equal(drive(batch, obs), drive(batch, obs))


def test_bad_observation_shape_is_a_clear_error() -> None:
    ctrl = wnchl.make_policy("nchl", (3, 2), np.zeros((5, 5))).controller()
    with pytest.raises(wnchl.WnchlError, match=r"observation must have shape \(3,\)"):
        ctrl.step(np.zeros(4))


@pytest.mark.parametrize("flush_every", [1, 3, 4])
def test_deferred_nchl_updates_match_eager_single_controllers(flush_every: int) -> None:
    # 130 x 130 > SMALL_LAYER weights: the middle layer takes the deferred (low-rank) path.
    from wnchl.models import ControllerOptions, NcHL
    from wnchl.models.nchl import SMALL_LAYER

    sizes = (3, 130, 130, 2)
    assert 130 * 130 > SMALL_LAYER
    rng = np.random.default_rng(10)
    n = Net(sizes).n_neurons
    rules = np.stack([rng.uniform(-1, 1, (n, 5)) * [0.1, 1, 1, 1, 1] for _ in range(3)])
    obs = rng.normal(size=(11, 3, 3))
    opts = ControllerOptions(w0="uniform", seed=2)
    batch = NcHL(sizes, rules, opts, batched=True, flush_every=flush_every)
    batch.reset()
    out = np.stack([batch.step(o) for o in obs])
    for k in range(3):
        p = wnchl.make_policy("nchl", sizes, rules[k], w0="uniform", seed=2)
        ctrl = p.controller()
        single = drive(ctrl, obs[:, k])
        assert np.max(np.abs(out[:, k] - single)) < 1e-10
        # Reading the weights folds the pending updates: they equal the eager ones.
        for wb, ws in zip(batch.weights, ctrl.weights, strict=True):
            assert np.max(np.abs(wb[k] - ws)) < 1e-10


def test_quantize_rounds_half_up_and_saturates() -> None:
    from wnchl.models.base import quantize

    x = np.array([1.0, -1.0, 0.5 / 128, -0.5 / 128, 0.3, 127.4 / 128])
    q = quantize(x, "int8")
    np.testing.assert_array_equal(q * 128, [127, -128, 1, 0, 38, 127])
    assert quantize(x, "float") is x


@pytest.mark.parametrize("activation_dtype,scale", [("int8", 128.0), ("int16", 32768.0)])
@pytest.mark.parametrize("mw,form", [(2, "slot caches"), (12, "compact caches"), (12, "window")])
def test_quantised_wnchl_matches_naive_quantised_loops(
    activation_dtype: str, scale: float, mw: int, form: str, monkeypatch
) -> None:
    def q(v: float) -> float:
        return min(max(np.floor(v * scale + 0.5), -scale), scale - 1) / scale

    if form == "window":
        monkeypatch.setattr(wnchl_form, "COMPACT_CACHE_MAX_BYTES", 0)
    rng = np.random.default_rng(11)
    sizes = (4, 6, 3)
    rules = rng.uniform(-1, 1, (Net(sizes).n_neurons, 5)) * [2.0 / mw, 1, 1, 1, 1]
    obs = rng.normal(size=(60, 4))
    ctrl = wnchl.make_policy("wnchl", sizes, rules, mw=mw).controller(
        activation_dtype=activation_dtype
    )
    assert ctrl.form == form
    fast = drive(ctrl, obs)
    slow = drive(NaiveWNcHL(sizes, rules, mw, q=q), obs)
    # Both round the same float64 values; a tie can flip only on a 1e-16 difference.
    assert np.max(np.abs(fast - slow)) < 1e-9
    assert np.all(fast * scale == np.round(fast * scale))  # on the fixed-point grid
    for a in ctrl.activations:
        assert np.all(a * scale == np.round(a * scale))
    plain = drive(wnchl.make_policy("wnchl", sizes, rules, mw=mw).controller(), obs)
    assert 0 < np.max(np.abs(fast - plain)) < 50 / scale


@pytest.mark.parametrize(
    "bad",
    [
        {"dtype": "int8"},
        {"dtype": "no-such-type"},
        {"input_activation": "relu"},
        {"activation_dtype": "int4"},
        {"arithmetic": "fixed"},  # planned, not there yet
        {"w0": "normal"},
        {"seed": -1},
        {"seed": 1.5},
        {"seed": True},
    ],
)
def test_controller_options_refuse_bad_values(bad: dict) -> None:
    from wnchl.models import ControllerOptions

    with pytest.raises(wnchl.WnchlError):
        ControllerOptions(**bad)
    with pytest.raises(wnchl.WnchlError):
        ControllerOptions().replace(**bad)


def test_controller_options_reach_every_model() -> None:
    from wnchl.models import HL, ControllerOptions, NcHL, WNcHL

    rng = np.random.default_rng(12)
    sizes = (3, 5, 2)
    net = Net(sizes)
    obs = rng.normal(0, 3, (20, 3))
    opts = ControllerOptions(
        dtype="float32", input_activation="identity", activation_dtype="int16", w0="uniform", seed=4
    )
    for cls, model, kw in ((HL, "hl", {}), (NcHL, "nchl", {}), (WNcHL, "wnchl", {"mw": 3})):
        rules = rng.uniform(-1, 1, net.table_shape(model))
        w0 = "zeros" if model == "wnchl" else "uniform"
        p = wnchl.make_policy(
            model, sizes, rules, input_activation="identity", w0=w0, seed=4, mw=kw.get("mw")
        )
        direct = cls(sizes, rules, opts.replace(w0=w0), **kw)
        assert direct.dtype == np.float32 and direct.options.activation_dtype == "int16"
        via_policy = p.controller(np.float32, activation_dtype="int16")
        np.testing.assert_array_equal(drive(direct, obs), drive(via_policy, obs))
        if model != "wnchl":  # the seed reaches W⁰
            other = cls(sizes, rules, opts.replace(seed=5), **kw)
            assert not np.array_equal(drive(direct, obs), drive(other, obs))
    with pytest.raises(wnchl.WnchlError, match="ControllerOptions"):
        NcHL(sizes, np.zeros((10, 5)), {"dtype": "float32"})  # type: ignore[arg-type]


@pytest.mark.parametrize("batched", [False, True, "window sums"])
@pytest.mark.parametrize("mw,steps", [(3, 10), (3, 2), (20, 35), (20, 7)])
def test_wnchl_load_window_resumes_exactly(mw: int, steps: int, batched, monkeypatch) -> None:
    from wnchl.models import WNcHL

    if batched == "window sums":  # a single controller too big for compact caches
        monkeypatch.setattr(wnchl_form, "COMPACT_CACHE_MAX_BYTES", 0)
        monkeypatch.setattr(wnchl_form, "SLOT_CACHE_MAX_MW", 0)
        batched = False
    rng = np.random.default_rng(16)
    sizes = (4, 6, 3)
    rules = rng.uniform(-1, 1, (Net(sizes).n_neurons, 5)) * [0.2, 1, 1, 1, 1]
    if batched:
        rules = np.stack([rules, rng.uniform(-1, 1, rules.shape)])
    obs = rng.normal(size=(steps + 10, *rules.shape[:-2], 4))
    a = WNcHL(sizes, rules, mw=mw, batched=batched)
    assert a.form == wnchl_form.choose_form(Net(sizes), mw, batched, 8)
    a.reset()
    for o in obs[:steps]:
        a.step(o)
    b = WNcHL(sizes, rules, mw=mw, batched=batched)
    b.reset()
    b.step(obs[0] * 5)  # some other state first
    window = a.window if batched else a.window[0]
    b.load_window(window.copy(), head=a.head, filled=a.filled)
    np.testing.assert_array_equal(
        np.stack([b.step(o) for o in obs[steps:]]), np.stack([a.step(o) for o in obs[steps:]])
    )
    with pytest.raises(wnchl.WnchlError, match="window must have shape"):
        b.load_window(np.zeros((mw + 1, 13)))
    with pytest.raises(wnchl.WnchlError, match="head must be"):
        b.load_window(window, head=1, filled=0)
