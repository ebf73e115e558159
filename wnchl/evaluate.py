"""Evaluate genomes on a task: genome -> policy -> controller -> episodes -> fitness.

An :class:`EvalSpec` is everything a worker needs to rebuild the task and the
policy layout by itself (it is small and picklable; the task is looked up by
name in each worker, so one simulator world per worker is built once and reused).
Episode seeds come from (run seed, generation, genome index, episode), so a
genome's fitness does not depend on which worker or backend evaluates it.
"""

from __future__ import annotations

import importlib
import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from wnchl.errors import WnchlError
from wnchl.seeding import STREAM_EPISODE, STREAM_EVAL, seed_for

if TYPE_CHECKING:
    from wnchl.policy import Policy
    from wnchl.progress import Progress
    from wnchl.tasks.base import Env, Task
    from wnchl.tasks.runner import Controller, ControllerSource


@dataclass(frozen=True)
class EvalSpec:
    """How to turn a genome into episodes.

    Attributes:
        task: task registry name, e.g. ``"ant-medium"``.
        model: ``"hl"``, ``"nchl"`` or ``"wnchl"``.
        episodes: K, episodes per genome; the fitness is their mean.
        mw: WNcHL window length (None for other models).
        eta: fixed η; None = the task's own setting (``task.fixed_eta``).
        input_activation, w0, policy_seed: passed to ``wnchl.policy_from_genome``.
        arithmetic, activation_dtype: how the controller computes (``Policy.controller``):
            "fixed" evolves the integer controller that a fixed-point export runs.
        max_steps: episode limit; None = the task's ``max_steps``.
        env_seed: seed the worker's env is built with (the same in every worker).
        task_kwargs: keyword arguments for ``make_task``.
        plugins: modules imported in every worker before the task lookup
            (modules that ``register_task`` a user's own tasks).
    """

    task: str
    model: str
    episodes: int = 1
    mw: int | None = None
    eta: float | None = None
    input_activation: str = "tanh"
    w0: str = "zeros"
    arithmetic: str = "float"
    activation_dtype: str | None = None
    policy_seed: int = 0
    max_steps: int | None = None
    env_seed: int = 0
    task_kwargs: dict[str, Any] = field(default_factory=dict)
    plugins: tuple[str, ...] = ()

    def make_task(self) -> Task:
        from wnchl.tasks.base import make_task

        for mod in self.plugins:
            importlib.import_module(mod)
        return make_task(self.task, **self.task_kwargs)

    def policy_kwargs(self, task: Task) -> dict[str, Any]:
        eta = self.eta if self.eta is not None else task.fixed_eta
        return dict(
            model=self.model,
            sizes=tuple(task.sizes),
            mw=self.mw,
            eta=eta,
            input_activation=self.input_activation,
            w0=self.w0,
            seed=self.policy_seed,
            task=self.task,
        )


@dataclass(frozen=True)
class EvalResult:
    """One genome's score: mean fitness over its episodes, total env steps, or an error."""

    fitness: float
    steps: int
    error: str | None = None


def episode_seeds(seed: int, generation: int, index: int, episodes: int) -> list[int]:
    """The episode seeds of genome ``index`` in ``generation`` of run ``seed``."""
    return [seed_for(seed, STREAM_EPISODE, generation, index, k) for k in range(episodes)]


class Evaluator:
    """A worker's evaluator: one task and one env, built once and reused."""

    def __init__(self, spec: EvalSpec) -> None:
        self.spec = spec
        self.task = spec.make_task()
        self._pkw = spec.policy_kwargs(self.task)
        self._env: Env | None = None

    @property
    def env(self) -> Env:
        if self._env is None:
            self._env = self.task.make_env(self.spec.env_seed)
        return self._env

    def policy(self, genome: np.ndarray) -> Policy:
        import wnchl

        return wnchl.policy_from_genome(np.asarray(genome, dtype=np.float64), **self._pkw)

    def evaluate(self, genome: np.ndarray, seeds: list[int]) -> EvalResult:
        """Mean fitness of ``genome`` over one episode per seed; errors are returned, not raised."""
        from wnchl.tasks.runner import run_episode

        try:
            ctrl = self.policy(genome).controller(
                arithmetic=self.spec.arithmetic, activation_dtype=self.spec.activation_dtype
            )
            total, steps = 0.0, 0
            limit = self.spec.max_steps if self.spec.max_steps is not None else self.task.max_steps
            for s in seeds:
                res = run_episode(
                    ctrl, self.env, self.task.make_fitness(), seed=int(s), max_steps=limit
                )
                if not math.isfinite(res.fitness):
                    return EvalResult(
                        math.nan,
                        steps + res.steps,
                        f"non-finite fitness {res.fitness} (episode seed {s})",
                    )
                total += res.fitness
                steps += res.steps
            return EvalResult(total / len(seeds), steps)
        except Exception as exc:  # a simulator blow-up must not kill the whole run
            self.reset_env()
            return EvalResult(math.nan, 0, f"{type(exc).__name__}: {exc}")

    def reset_env(self) -> None:
        """Drop the env (after an exception its world may be in a broken state)."""
        env, self._env = self._env, None
        if env is not None:
            try:
                env.close()
            except Exception:  # noqa: BLE001 - best effort on an already broken env
                pass

    def close(self) -> None:
        self.reset_env()


class EvaluationError(WnchlError):
    """An evaluation that failed twice (or once with retries off)."""


def evaluate_population(
    backend: Any,
    genomes: np.ndarray,
    *,
    seed: int,
    generation: int,
    episodes: int,
    retry: bool = True,
) -> tuple[np.ndarray, int, int]:
    """Fitness of every genome, through ``backend`` (see :mod:`wnchl.parallel`).

    Returns ``(fitness (P,), env_steps, evaluations)``. A failed evaluation (an
    exception or a non-finite fitness) is retried once with the same seeds when
    ``retry``; if it fails again an :class:`EvaluationError` names the genome
    index, its seeds and the cause. A NaN never reaches the caller.
    """
    seeds = [episode_seeds(seed, generation, i, episodes) for i in range(len(genomes))]
    results = backend.evaluate(genomes, seeds)
    evaluations = len(results)
    bad = [i for i, r in enumerate(results) if r.error is not None]
    if bad and retry:
        again = backend.evaluate(genomes[bad], [seeds[i] for i in bad])
        evaluations += len(again)
        for i, r in zip(bad, again, strict=True):
            if r.error is None:
                results[i] = r
        bad = [i for i in bad if results[i].error is not None]
    if bad:
        i = bad[0]
        more = f" (and {len(bad) - 1} more)" if len(bad) > 1 else ""
        raise EvaluationError(
            f"generation {generation}: evaluation of genome {i} failed"
            f"{' twice' if retry else ''} (episode seeds {seeds[i]}): {results[i].error}{more}"
        )
    fitness = np.array([r.fitness for r in results], dtype=np.float64)
    return fitness, int(sum(r.steps for r in results)), evaluations


# --- scoring one policy over many episodes (``wnchl eval``) -------------------------


def eval_seeds(seed: int, episodes: int) -> list[int]:
    """Seeds of the ``episodes`` test rollouts of ``wnchl eval`` (a stream of their own)."""
    return [seed_for(seed, STREAM_EVAL, k) for k in range(episodes)]


class PolicyScorer:
    """One agent (a policy, or a controller / baseline), one task and one env, reused
    across episodes; calling it with a seed runs one episode and returns its fitness."""

    def __init__(
        self, task: Task, agent: ControllerSource | Controller, max_steps: int | None
    ) -> None:
        from wnchl.tasks.runner import as_controller

        self.task = task
        self.ctrl = as_controller(agent)
        self.limit = max_steps if max_steps is not None else task.max_steps
        self.env = task.make_env(0)

    def __call__(self, seed: int) -> float:
        from wnchl.tasks.runner import run_episode

        res = run_episode(
            self.ctrl, self.env, self.task.make_fitness(), seed=int(seed), max_steps=self.limit
        )
        if not math.isfinite(res.fitness):
            raise WnchlError(f"episode with seed {seed} gave a non-finite fitness ({res.fitness})")
        return res.fitness

    def close(self) -> None:
        self.env.close()


def _score(scorer: PolicyScorer, seed: int) -> float:
    return scorer(seed)


def evaluate_policy(
    agent: ControllerSource | Controller,
    task: Task,
    seeds: list[int],
    *,
    workers: int = 1,
    max_steps: int | None = None,
    progress: Progress | None = None,
) -> np.ndarray:
    """Fitness of ``agent`` (a policy, or a controller / baseline) in one episode per seed.

    With ``workers > 1`` the episodes run in a :class:`~wnchl.pool.WorkerPool`, one env
    per worker; the result is the same as serial (each episode depends only on its seed).
    ``progress``: a :class:`wnchl.progress.Progress` told of each finished episode.
    """
    task, seeds, workers, max_steps = _check_evaluate_args(agent, task, seeds, workers, max_steps)
    tick = progress.update if progress is not None else (lambda n=1: None)
    out: list[float] = []
    if workers <= 1:
        scorer = PolicyScorer(task, agent, max_steps)
        try:
            for s in seeds:
                out.append(scorer(s))
                tick(1)
            return np.array(out)
        finally:
            scorer.close()
    from wnchl.pool import WorkerPool

    with WorkerPool(workers, PolicyScorer, task, agent, max_steps) as pool:
        for f in pool.imap(_score, seeds):  # in order
            out.append(f)
            tick(1)
        return np.array(out)


def _check_evaluate_args(
    agent: object, task: object, seeds: object, workers: object, max_steps: object
) -> tuple[Task, list[int], int, int | None]:
    """The arguments of :func:`evaluate_policy` checked as :func:`wnchl.rollout` checks
    its own (a task name is made into its task; seeds are ints >= 0)."""
    from wnchl.errors import ArgumentError
    from wnchl.limits import check_seed, integer
    from wnchl.tasks.base import Task, make_task

    if isinstance(task, str):
        task = make_task(task)
    if not isinstance(task, Task):
        raise ArgumentError(f"evaluate_policy: task must be a Task or a task name, got {task!r}")
    if not (hasattr(agent, "controller") or hasattr(agent, "step")):
        raise ArgumentError(f"evaluate_policy: expected a policy or a controller, got {agent!r}")
    if isinstance(seeds, str | bytes) or not hasattr(seeds, "__iter__"):
        raise ArgumentError(f"evaluate_policy: seeds must be a list of ints, got {seeds!r}")
    checked = [check_seed(s, "evaluate_policy: seed") for s in seeds]
    w = integer("evaluate_policy: workers", workers, lo=1)
    steps = None if max_steps is None else integer("evaluate_policy: max_steps", max_steps, lo=1)
    return task, checked, w, steps
