"""Backends: serial, process pool and Ray give bitwise the same fitness; bad evaluations
are retried once, then reported with the genome index and seeds."""

from __future__ import annotations

import numpy as np
import pytest
from test_es_toytask import register_toy

import wnchl
from wnchl.evaluate import EvalSpec, EvaluationError, episode_seeds, evaluate_population
from wnchl.parallel import _chunks, make_backend

register_toy()
SPEC = EvalSpec(task="toy-target", model="nchl", episodes=2, plugins=("test_es_toytask",))
DIM = wnchl.genome_size("nchl", (3, 4, 2), False)


def _genomes(n: int = 13) -> np.ndarray:
    return np.random.default_rng(0).uniform(-1, 1, (n, DIM))


def _naive_fitness(genome: np.ndarray, seeds: list[int]) -> float:
    task = wnchl.make_task("toy-target")
    pol = wnchl.policy_from_genome(genome, model="nchl", sizes=(3, 4, 2), task="toy-target")
    return float(np.mean([wnchl.rollout(pol, task, seed=s) for s in seeds]))


def test_chunks_cover_the_population_in_order() -> None:
    for n, w in [(1, 2), (13, 2), (40, 3), (500, 2)]:
        idx = [i for r in _chunks(n, w) for i in r]
        assert idx == list(range(n))


def test_serial_matches_a_naive_rollout_loop() -> None:
    g = _genomes(4)
    b = make_backend("serial", SPEC)
    f, steps, evals = evaluate_population(b, g, seed=3, generation=2, episodes=2)
    b.close()
    want = [_naive_fitness(g[i], episode_seeds(3, 2, i, 2)) for i in range(4)]
    assert np.array_equal(f, want) and steps == 4 * 2 * 8 and evals == 4


def test_process_pool_is_bitwise_equal_to_serial() -> None:
    g = _genomes()
    serial = make_backend("serial", SPEC)
    pool = make_backend("process", SPEC, workers=2)
    try:
        fs, *_ = evaluate_population(serial, g, seed=1, generation=5, episodes=2)
        fp, *_ = evaluate_population(pool, g, seed=1, generation=5, episodes=2)
        fp2, *_ = evaluate_population(pool, g, seed=1, generation=5, episodes=2)  # reused workers
    finally:
        serial.close()
        pool.close()
    assert np.array_equal(fs, fp) and np.array_equal(fp, fp2)


def test_episode_seeds_depend_on_seed_generation_and_index() -> None:
    a = episode_seeds(0, 1, 2, 3)
    assert a == episode_seeds(0, 1, 2, 3) and len(set(a)) == 3
    assert a != episode_seeds(0, 1, 3, 3) and a != episode_seeds(0, 2, 2, 3)
    assert a != episode_seeds(1, 1, 2, 3)


def test_a_flaky_evaluation_is_retried_once() -> None:
    g = _genomes(3)
    good = make_backend("serial", SPEC)
    want, *_ = evaluate_population(good, g, seed=0, generation=0, episodes=2)
    flaky = make_backend("serial", EvalSpec(**{**SPEC.__dict__, "task_kwargs": {"flaky": 1}}))
    got, _, evals = evaluate_population(flaky, g, seed=0, generation=0, episodes=2)
    assert np.array_equal(got, want) and evals == 4  # 3 + 1 retry


def test_a_nan_fitness_fails_with_the_genome_index_and_seeds() -> None:
    g = _genomes(3)
    spec = EvalSpec(**{**SPEC.__dict__, "task_kwargs": {"nan_above": -10.0}})
    b = make_backend("serial", spec)
    with pytest.raises(
        EvaluationError,
        match=r"genome 0 failed twice \(episode seeds \[\d+, "
        r"\d+\]\): non-finite fitness nan.*and 2 more",
    ):
        evaluate_population(b, g, seed=0, generation=4, episodes=2)
    with pytest.raises(EvaluationError, match="generation 4: evaluation of genome 0 failed "):
        evaluate_population(b, g, seed=0, generation=4, episodes=2, retry=False)


def test_bad_backend_settings() -> None:
    from wnchl.errors import ConfigError

    with pytest.raises(ConfigError, match="unknown backend"):
        make_backend("mpi", SPEC, 2)
    with pytest.raises(ConfigError, match="workers"):
        make_backend("process", SPEC, 0)


def _strip(log: list[dict]) -> list[dict]:
    return [{k: v for k, v in r.items() if k not in ("gen_time", "wall_time")} for r in log]


def _train(tmp_path, name: str, **kw) -> list[dict]:
    from wnchl.train import make_config, read_log, train

    cfg = make_config(
        dict(
            task="toy-target",
            model="nchl",
            es="es2",
            pop=10,
            gens=3,
            episodes=2,
            out=str(tmp_path / name),
            plugins=["test_es_toytask"],
            **kw,
        )
    )
    train(cfg, progress="off")
    return _strip(read_log(tmp_path / name))


def test_train_logs_are_identical_for_1_and_2_workers(tmp_path) -> None:
    one = _train(tmp_path, "w1", workers=1)
    two = _train(tmp_path, "w2", workers=2)
    assert one == two and len(one) == 3
    a = wnchl.load_policy(tmp_path / "w1" / "best.policy")
    b = wnchl.load_policy(tmp_path / "w2" / "best.policy")
    assert np.array_equal(a.rules, b.rules)


@pytest.mark.slow
def test_ray_backend_gives_the_same_log_as_the_process_backend(tmp_path) -> None:
    pytest.importorskip("ray", reason="Ray is not installed (pip install 'wnchl[ray]')")
    assert _train(tmp_path, "ray", workers=2, backend="ray") == _train(tmp_path, "proc", workers=2)


@pytest.mark.slow
@pytest.mark.parametrize("preset", ["ant-medium", "vsr-worm-low"])
def test_physics_runs_are_identical_for_1_and_2_workers(tmp_path, preset) -> None:
    # The real simulators (one world per worker, reused across episodes) must not make a
    # genome's fitness depend on which worker ran it, or on what that worker ran before.
    from wnchl.train import make_config, read_log, train

    logs = []
    for workers in (1, 2):
        out = tmp_path / f"{preset}-{workers}"
        cfg = make_config(
            dict(
                task=preset,
                model="wnchl",
                mw=2,
                es="es1",
                pop=6,
                gens=2,
                max_steps=40,
                workers=workers,
                out=str(out),
            )
        )
        train(cfg, progress="off")
        logs.append(_strip(read_log(out)))
    assert logs[0] == logs[1] and len(logs[0]) == 2


@pytest.mark.slow
def test_an_ant_genome_scores_the_same_alone_and_anywhere_in_any_pool() -> None:
    # One world per worker is reused across genomes: a genome's fitness must not depend
    # on what ran before it in that world, on its position, or on the worker count.
    spec = EvalSpec(task="ant-medium", model="nchl", max_steps=60)
    dim = wnchl.genome_size("nchl", wnchl.make_task("ant-medium").sizes, False)
    g = np.random.default_rng(4).uniform(-1, 1, (7, dim))
    seeds = [episode_seeds(2, 0, i, 2) for i in range(len(g))]
    order = np.random.default_rng(5).permutation(len(g))
    serial = make_backend("serial", spec)
    pool = make_backend("process", spec, workers=2)
    try:
        together = serial.evaluate(g, seeds)
        alone = []
        for i in range(len(g)):  # each in a fresh world
            fresh = make_backend("serial", spec)
            alone += fresh.evaluate(g[i : i + 1], [seeds[i]])
            fresh.close()
        pooled = pool.evaluate(g[order], [seeds[i] for i in order])
    finally:
        serial.close()
        pool.close()
    want = [r.fitness for r in alone]
    assert len(set(want)) == len(want)  # distinct genomes, distinct scores
    assert [r.fitness for r in together] == want
    assert [pooled[k].fitness for k in np.argsort(order)] == want


def test_ray_keeps_the_clis_sigterm_handler(monkeypatch) -> None:
    # ray.init replaces SIGTERM's handler with its own sys.exit, which skipped the clean
    # stop (checkpoint, resume hint, exit 143); the backend puts the caller's back.
    import signal

    from wnchl import parallel

    class FakeRay:
        def is_initialized(self) -> bool:
            return False

        def init(self, **kwargs) -> None:
            signal.signal(signal.SIGTERM, lambda *a: None)  # what Ray does

        def remote(self, **kwargs):
            return lambda cls: type("Remote", (), {"remote": staticmethod(lambda *a: None)})

    monkeypatch.setattr(parallel, "_import_ray", lambda: FakeRay())

    def ours(signum, frame) -> None:
        raise KeyboardInterrupt

    previous = signal.signal(signal.SIGTERM, ours)
    try:
        parallel.RayBackend(EvalSpec(task="vsr-worm-high", model="nchl"), 2)
        assert signal.getsignal(signal.SIGTERM) is ours
    finally:
        signal.signal(signal.SIGTERM, previous)
