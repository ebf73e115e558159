"""The Ant's C step (ant_kernel.c) against pybullet's Python calls: the same bits, or no kernel."""

from __future__ import annotations

import numpy as np
import pytest

from wnchl.tasks import ant_kernel
from wnchl.tasks.ant import AntEnv


@pytest.fixture
def fresh_kernel(monkeypatch):
    """Each test loads (and may refuse) the kernel anew; the cache is restored after."""
    ant_kernel._load.cache_clear()
    yield monkeypatch
    ant_kernel._load.cache_clear()


def _episodes(env: AntEnv) -> list:
    """Three episodes: float64 actions past the clip, float32 ones, a bang-bang gait."""
    rng = np.random.default_rng(5)
    out: list = []
    for ep in range(3):
        obs, info = env.reset(seed=ep)
        out.append((obs.tobytes(), info["x"], info["y"]))
        for t in range(300):
            if ep == 0:
                a = rng.uniform(-1.3, 1.3, 8)
            elif ep == 1:
                a = rng.uniform(-1, 1, 8).astype(np.float32)
            else:
                a = np.where((t // 10) % 2 == 0, 1.0, -1.0) * np.array([1, -1] * 4)
            obs, r, term, trunc, info = env.step(a)
            out.append((obs.tobytes(), r, term, trunc, sorted(info.items()), env.joints_at_limit))
            if term or trunc:
                break
    return out


def test_kernel_steps_are_the_python_calls_bit_for_bit(fresh_kernel) -> None:
    fast = AntEnv(seed=0)
    fresh_kernel.setenv("WNCHL_ANT_KERNEL", "0")
    slow = AntEnv(seed=0)
    try:
        assert fast._kernel is not None, "the kernel did not bind (no compiler, or pybullet?)"
        assert slow._kernel is None
        a, b = _episodes(fast), _episodes(slow)
        assert len(a) == len(b) > 500
        assert a == b
        # Both worlds are at the same state afterwards, read either way.
        assert fast._kernel.observe() == fast._read_state() == slow._read_state()
    finally:
        fast.close()
        slow.close()


def test_a_table_that_is_not_the_client_array_is_refused(fresh_kernel) -> None:
    # sNumPhysicsClients is an int, not 1024 pointers: the kernel must not trust it.
    fresh_kernel.setattr(ant_kernel, "_CLIENTS", "sNumPhysicsClients")
    env = AntEnv(seed=0)
    try:
        assert env._kernel is None
        obs, _ = env.reset(seed=1)
        assert env.step(np.zeros(8))[0].shape == obs.shape  # the Python calls still run
    finally:
        env.close()


def test_another_pybullet_api_version_is_refused(fresh_kernel) -> None:
    # Another SHARED_MEMORY_MAGIC_NUMBER may mean other struct layouts than the kernel's.
    fresh_kernel.setattr(ant_kernel, "API_VERSION", ant_kernel.API_VERSION + 1)
    env = AntEnv(seed=0)
    try:
        assert env._kernel is None
    finally:
        env.close()


def test_a_handle_that_reads_another_world_is_refused(fresh_kernel) -> None:
    env = AntEnv(seed=0)
    try:
        assert ant_kernel.StepKernel.bind(env) is not None
        other = AntEnv(seed=0)
        try:
            other.reset(seed=0, options={"qpos": np.full(8, 0.05)})
            env.reset(seed=0)
            # A handle whose state differs from what Python reads for env is not env's.
            fresh_kernel.setattr(env, "_read_state", other._read_state)
            assert ant_kernel.StepKernel.bind(env) is None
        finally:
            other.close()
    finally:
        env.close()


def test_elf_symbols_reads_a_symbol_table_and_ignores_other_files(tmp_path) -> None:
    import pybullet

    syms = ant_kernel.elf_symbols(pybullet.__file__, {"sPhysicsClients1", "b3CanSubmitCommand"})
    assert syms["sPhysicsClients1"][1:] == (8 * 1024, 1)  # 1024 pointers, STT_OBJECT
    assert syms["b3CanSubmitCommand"][2] == 2  # STT_FUNC
    text = tmp_path / "not-elf.so"
    text.write_bytes(b"#!/bin/sh\n")
    assert ant_kernel.elf_symbols(str(text), {"x"}) == {}


def test_an_unusable_build_cache_falls_back_to_the_python_calls(fresh_kernel, tmp_path, capsys):
    blocker = tmp_path / "cache"
    blocker.write_text("a file where the cache directory should be")
    fresh_kernel.setenv("WNCHL_CACHE_DIR", str(blocker / "sub"))
    env = AntEnv(seed=0)
    try:
        assert env._kernel is None
        assert env.reset(seed=0)[0].shape == (28,)
    finally:
        env.close()
    assert "Ant step kernel is not available here" in capsys.readouterr().err
