"""The compiled VSR kernel against its Python/numpy reference (the fallback): the same bits.

The episodes are chaotic, so a single differing bit anywhere (sensing, the springs'
per-step parameters, dyn4j's continuous collision pass) shows up as a different
observation stream within a few hundred steps; the episodes here are long enough to
include CCD events (counted) and ground contact.
"""

import gc
import math

import numpy as np
import pytest

import wnchl
from wnchl import cbridge
from wnchl.tasks import make_task
from wnchl.tasks.vsr import ccd, kernel
from wnchl.tasks.vsr.env import DT, VSREnv
from wnchl.tasks.vsr.terrain import GROUND_DEPTH

needs_kernel = pytest.mark.skipif(kernel.load() is None, reason="no C compiler for the kernel")


def _controller(kind, task, seed):
    if kind == "nchl":
        rules = np.random.default_rng(seed).normal(0.0, 0.3, (sum(task.sizes), 5))
        return wnchl.make_policy("nchl", task.sizes, rules, eta=0.1).controller()
    rng = np.random.default_rng(seed)

    class Random:  # out-of-range values exercise the clipping
        def reset(self):
            pass

        def step(self, obs):
            a = rng.uniform(-1.5, 1.5, task.sizes[-1])
            if kind == "bad":  # and NaN / ±inf signals, now and then
                a[rng.random(a.shape) < 0.1] = np.nan
                a[rng.random(a.shape) < 0.05] = np.inf
                a[rng.random(a.shape) < 0.05] = -np.inf
            return a

    return Random()


def _episode(monkeypatch, use_kernel, preset, terrain, kind, seed, steps):
    monkeypatch.setattr(VSREnv, "use_kernel", use_kernel)
    task = make_task(preset, terrain=terrain)
    env = task.make_env(0)
    ctrl = _controller(kind, task, seed)
    ctrl.reset()
    obs, info = env.reset(seed=seed)
    assert (env._kernel is not None) == use_kernel
    stream, xs, contacts = [obs], [info["x"]], []
    for _ in range(steps):
        obs, _, _, _, info = env.step(ctrl.step(obs))
        stream.append(obs)
        xs.append(info["x"])
        # ground contacts as counted by the callbacks (C with the kernel, Python without)
        contacts.append(np.concatenate([env.sensors._contacts, env._ccd.touching.ravel()]))
    assert sum(c[: env.action_size].sum() for c in contacts) > 0  # the robot touched ground
    state = env.sensors.read_state()
    if env._kernel is None:
        # The kernel computes the springs' parameters right after sensing (for the
        # next step), the reference just before the step: bring it to the same point.
        env._update_springs()
    fields = env._fields.copy()
    return np.array(stream), np.array(xs), state, fields, np.array(contacts), env.ccd_events


@needs_kernel
@pytest.mark.parametrize(
    "preset, terrain, kind, seed, steps",
    [
        ("vsr-biped-high", "hilly-3-30-0", "nchl", 0, 240),
        ("vsr-biped-low", "flat", "random", 3, 150),
        ("vsr-worm-high", "hilly-3-30-1", "nchl", 1, 120),
        ("vsr-biped-medium", "flat", "bad", 4, 150),
    ],
)
def test_kernel_and_fallback_give_the_same_bits(monkeypatch, preset, terrain, kind, seed, steps):
    fast = _episode(monkeypatch, True, preset, terrain, kind, seed, steps)
    ref = _episode(monkeypatch, False, preset, terrain, kind, seed, steps)
    for a, b in zip(fast[:5], ref[:5], strict=True):
        assert a.tobytes() == b.tobytes()
    assert fast[5] == ref[5]
    if preset.startswith("vsr-biped"):
        assert fast[5] > 0  # the CCD pass did move bodies in these episodes


@needs_kernel
def test_python_contact_callbacks_with_the_kernel_step(monkeypatch):
    # The kernel's table of live kernels full: contacts counted in Python, same bits.
    monkeypatch.setattr(kernel.StepKernel, "arm", lambda self, space, a, b: False)
    fast = _episode(monkeypatch, True, "vsr-biped-high", "hilly-3-30-0", "nchl", 0, 150)
    monkeypatch.undo()
    ref = _episode(monkeypatch, False, "vsr-biped-high", "hilly-3-30-0", "nchl", 0, 150)
    for a, b in zip(fast[:5], ref[:5], strict=True):
        assert a.tobytes() == b.tobytes()


@needs_kernel
def test_spaces_freed_after_their_kernel_are_safe():
    # A space reports separations when it is freed, possibly after its kernel: the C
    # callbacks must then do nothing. Worlds dropped in contact, collected, then reused.
    task = make_task("vsr-biped-low", terrain="flat")
    for seed in range(4):
        env = task.make_env(0)
        env.reset(seed=seed)
        for _ in range(90):  # lands: in contact when dropped
            env.step(np.zeros(env.action_size))
        assert env.sensors._contacts.sum() > 0
        env.reset(seed=seed + 1)  # a fresh world while the old one is in contact
        del env
        gc.collect()
    ffi, lib = kernel.load()
    k = ffi.new("vsr_t *")
    ident, other = lib.vsr_register(k), lib.vsr_register(k)
    assert ident != 0 and other not in (0, ident)
    lib.vsr_unregister(ident)
    lib.vsr_unregister(other)
    lib.vsr_on_begin(ffi.NULL, ffi.NULL, ffi.cast("void *", ident))  # gone: no effect
    lib.vsr_on_separate(ffi.NULL, ffi.NULL, ffi.cast("void *", ident))


@needs_kernel
def test_ccd_kernel_and_reference_agree_on_random_sweeps():
    # Random states of a built biped near and inside a hilly ground, fast motions.
    env = make_task("vsr-biped-high", terrain="hilly-3-30-0").make_env(0)
    env.reset(seed=0)
    built, ter = env.built, env.terrain
    args = (
        ccd.ground_quads(ter.xs.tolist(), ter.ys.tolist(), GROUND_DEPTH),
        built.corner_body.tolist(),
        built.corner_centre.tolist(),
        [tuple(b.center_of_gravity) for b in built.bodies],
        [b.mass for b in built.bodies],
        [b.moment for b in built.bodies],
        DT,
    )
    fast, ref = ccd.RobotCCD(*args, use_kernel=True), ccd.RobotCCD(*args, use_kernel=False)
    assert fast._kernel is not None and ref._kernel is None
    rng = np.random.default_rng(5)
    base = env.sensors._cs.copy()
    n_events = 0
    for k in range(150):
        rows = base.copy()
        rows[:, 0] += rng.normal(0.0, 0.5)  # angle
        rows[:, 1] += rng.uniform(-20.0, 60.0)  # x: also over the left end wall
        rows[:, 2] += rng.uniform(-9.0, 1.0)  # y: above, at and inside the ground
        rows[:, 3:5] = rng.normal(0.0, 20.0, (len(rows), 2))
        rows[:, 5] = rng.normal(0.0, 5.0, len(rows))
        touching = rng.random(fast.touching.shape) < 0.05
        fast.touching[:] = ref.touching[:] = touching
        a, b = fast.events(rows), ref.events(rows.tolist())
        assert a == b, k
        n_events += len(a)
    assert n_events > 50


def test_toi_stops_a_falling_square_at_the_surface():
    # Flat ground at y = 0; a square whose bottom is 0.4 m up falls 1 m in one step:
    # conservative advancement finds t = 0.4, and dyn4j's solver leaves it touching.
    quads = ccd.ground_quads([0.0, 100.0], [0.0, 0.0], GROUND_DEPTH)
    t0 = (1.0, 0.0, 0.0, 1.0, 50.0, 1.0)
    t1 = (1.0, 0.0, 0.0, 1.0, 50.0, 0.0)
    hit = ccd.square_toi(t0, t1, (0.0, -1.0), 0.0, quads, [0])
    assert hit is not None
    q, toi = hit
    assert q == 0 and toi[0] == pytest.approx(0.4, abs=1e-5)
    moved = ccd.lerp_transform(t0, t1, toi[0])
    assert moved[5] == pytest.approx(0.6, abs=1e-5)
    new = ccd.solve_toi(moved, ccd.SQUARE_INV_M, ccd.SQUARE_INV_I, toi)
    # dyn4j's GJK reports the touching corner, so the push also turns it a little.
    lowest = min(new[2] * x + new[3] * y + new[5] for x, y in ccd.SQUARE_VERTS)
    assert -2 * ccd.LINEAR_TOLERANCE <= lowest <= 1e-5
    assert abs(math.atan2(new[2], new[0])) < 0.01
    # Already touching that quad: no event; moving away: none either.
    assert ccd.square_toi(t0, t1, (0.0, -1.0), 0.0, quads, [1]) is None
    up = (1.0, 0.0, 0.0, 1.0, 50.0, 2.0)
    assert ccd.square_toi(t0, up, (0.0, 1.0), 0.0, quads, [0]) is None


def test_no_compiler_falls_back_to_the_reference(monkeypatch):
    def no_compiler(*args, **kwargs):
        raise cbridge.BuildError("no C compiler")

    monkeypatch.setattr(cbridge, "build", no_compiler)
    kernel._load.cache_clear()
    try:
        assert kernel.load() is None
        env = make_task("vsr-worm-low", terrain="flat").make_env(0)
        obs, _ = env.reset(seed=0)
        assert env._kernel is None and env._ccd._kernel is None
        obs, *_ = env.step(np.ones(env.action_size))
        assert np.all(np.isfinite(obs))
    finally:
        kernel._load.cache_clear()


def test_an_unusable_build_cache_falls_back_to_the_reference(monkeypatch, tmp_path, capsys):
    blocker = tmp_path / "cache"
    blocker.write_text("a file where the cache directory should be")
    monkeypatch.setenv("WNCHL_CACHE_DIR", str(blocker / "sub"))
    kernel._load.cache_clear()
    try:
        env = make_task("vsr-worm-low", terrain="flat").make_env(0)
        env.reset(seed=0)
        assert env._kernel is None
        assert "VSR step kernel is not available here" in capsys.readouterr().err
    finally:
        kernel._load.cache_clear()


def test_env_variable_turns_the_kernel_off(monkeypatch):
    monkeypatch.setenv("WNCHL_VSR_KERNEL", "0")
    assert kernel.load() is None
