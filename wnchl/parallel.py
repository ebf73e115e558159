"""Evaluation backends: serial, a local process pool, and Ray (optional extra).

Every backend has ``evaluate(genomes, seeds) -> list[EvalResult]`` (one result per
genome, in order) and ``close()``. Workers hold one :class:`~wnchl.evaluate.Evaluator`
each (one simulator world, built once and reused); the process pool hands out one
genome at a time, Ray chunks of consecutive genomes. Each genome's result depends
only on the genome and its episode seeds, so every backend and worker count gives
bitwise the same fitness as serial evaluation.
"""

from __future__ import annotations

import math
import os
import signal
import sys
import threading
from typing import Any

import numpy as np
from threadpoolctl import threadpool_limits

from wnchl.errors import ConfigError, WnchlError
from wnchl.evaluate import EvalResult, EvalSpec, Evaluator
from wnchl.pool import WorkerPool, single_thread_blas

BACKENDS = ("serial", "process", "ray")


def _chunks(n: int, workers: int, per_worker: int = 4) -> list[range]:
    """Consecutive index ranges, ~``per_worker`` per worker (Ray: fewer, larger calls)."""
    size = max(1, math.ceil(n / (workers * per_worker)))
    return [range(i, min(n, i + size)) for i in range(0, n, size)]


class SerialBackend:
    """Evaluate in this process with one env, on one core (BLAS limited to one thread
    while it evaluates, as in a pool worker: 1 worker means 1 core)."""

    name = "serial"
    workers = 1

    def __init__(self, spec: EvalSpec) -> None:
        self.evaluator = Evaluator(spec)

    def evaluate(self, genomes: np.ndarray, seeds: list[list[int]]) -> list[EvalResult]:
        with threadpool_limits(1):
            return [self.evaluator.evaluate(g, s) for g, s in zip(genomes, seeds, strict=True)]

    def close(self) -> None:
        self.evaluator.close()


# --- local process pool ------------------------------------------------------------


def _eval_one(ev: Evaluator, job: tuple[np.ndarray, list[int]]) -> EvalResult:
    return ev.evaluate(*job)


class ProcessBackend:
    """A local pool of ``workers`` processes, each with its own env, reused across generations.

    Genomes are handed out one at a time to whichever worker is free, so episodes of
    very different lengths (a fall after 20 steps, a full 1000) leave no worker idle
    but for the last genome.
    """

    name = "process"

    def __init__(self, spec: EvalSpec, workers: int) -> None:
        self.workers = int(workers)
        self._pool = WorkerPool(self.workers, Evaluator, spec)

    def evaluate(self, genomes: np.ndarray, seeds: list[list[int]]) -> list[EvalResult]:
        genomes = np.asarray(genomes, dtype=np.float64)
        return self._pool.map(_eval_one, list(zip(genomes, seeds, strict=True)))

    def close(self) -> None:
        self._pool.close()


# --- Ray ------------------------------------------------------------------------------


def _import_ray() -> Any:
    try:
        import ray
    except ImportError as exc:
        raise WnchlError(
            "the ray backend needs Ray: pip install 'wnchl[ray]' (or use --backend process)"
        ) from exc
    return ray


class RayBackend:
    """``workers`` Ray actors, each holding one Evaluator (one env), on a local or remote cluster.

    ``address=None`` starts a local Ray instance with ``num_cpus=workers``; otherwise
    it connects to ``address`` (``"auto"``, ``"ray://host:10001"``, ...). Workers get
    this process's ``sys.path`` so user plugins resolve the same way.
    """

    name = "ray"

    def __init__(self, spec: EvalSpec, workers: int, address: str | None = None) -> None:
        ray = _import_ray()
        self._ray = ray
        self.workers = int(workers)
        self._owns = not ray.is_initialized()
        if self._owns:
            env = {"env_vars": {"PYTHONPATH": os.pathsep.join(p for p in sys.path if p)}}
            kwargs: dict[str, Any] = dict(
                runtime_env=env,
                include_dashboard=False,
                log_to_driver=False,
                configure_logging=False,
            )
            if address is None:
                kwargs["num_cpus"] = self.workers
            else:
                kwargs["address"] = address
            # ray.init installs its own SIGTERM handler (sys.exit): keep the CLI's, which
            # stops a run as Ctrl-C does, with its checkpoint written.
            main = threading.current_thread() is threading.main_thread()
            term = signal.getsignal(signal.SIGTERM) if main else None
            ray.init(**kwargs)
            if term is not None:
                signal.signal(signal.SIGTERM, term)

        @ray.remote(num_cpus=1)
        class _Actor:
            def __init__(self, spec: EvalSpec) -> None:
                single_thread_blas()
                self.ev = Evaluator(spec)

            def run(self, genomes: np.ndarray, seeds: list[list[int]]) -> list[EvalResult]:
                return [self.ev.evaluate(g, s) for g, s in zip(genomes, seeds, strict=True)]

        self._actors = [_Actor.remote(spec) for _ in range(self.workers)]  # type: ignore[attr-defined]

    def evaluate(self, genomes: np.ndarray, seeds: list[list[int]]) -> list[EvalResult]:
        from ray.util import ActorPool

        genomes = np.asarray(genomes, dtype=np.float64)
        pool = ActorPool(self._actors)
        jobs = [
            (genomes[r.start : r.stop], seeds[r.start : r.stop])
            for r in _chunks(len(genomes), self.workers)
        ]
        out: list[EvalResult] = []
        # map (not map_unordered) returns chunks in submission order.
        for part in pool.map(lambda a, job: a.run.remote(*job), jobs):
            out.extend(part)
        return out

    def close(self) -> None:
        for a in self._actors:
            self._ray.kill(a)
        self._actors = []
        if self._owns:
            self._ray.shutdown()


def make_backend(
    name: str, spec: EvalSpec, workers: int = 1, address: str | None = None
) -> SerialBackend | ProcessBackend | RayBackend:
    """``"process"`` with 1 worker is the serial backend (no pool to start)."""
    if int(workers) != workers or workers < 1:
        raise ConfigError(f"workers must be an integer >= 1, got {workers!r}")
    if name == "serial" or (name == "process" and workers == 1):
        return SerialBackend(spec)
    if name == "process":
        return ProcessBackend(spec, workers)
    if name == "ray":
        return RayBackend(spec, workers, address)
    raise ConfigError(f"unknown backend {name!r} (known: {', '.join(BACKENDS)})")
