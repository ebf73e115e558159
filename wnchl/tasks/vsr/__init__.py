"""Voxel-based soft robots (VSR) on pymunk: the paper's worm and biped tasks.

Presets ``vsr-{worm,biped}-{low,medium,high}``: network ``n-n-voxels`` (one
hidden layer of the input size), η fixed at 0.1, 60 s episodes at 1/60 s.
Options (``make_task`` keyword arguments):

- ``terrain``: ``"train"`` (default: a fresh ``hilly-3-30-S`` per episode, S
  derived from the episode seed, see :func:`~wnchl.tasks.vsr.env.train_terrain_seed`),
  ``"validation"`` (``hilly-3-30-(seed mod 5)``: episode seeds 0–4 are the
  paper's validation terrains), ``"flat"`` or any ``"hilly-H-W-SEED"``.
- ``episode_steps``: control steps per episode (3600).

A custom robot: ``make_task("vsr", shape="1111/1111/1001", sensors="av av av avl /
a a a al / at - - atl")`` (see :mod:`wnchl.tasks.vsr.robot` for the format).
"""

from __future__ import annotations

from typing import Any

from wnchl.errors import WnchlError
from wnchl.limits import MAX_INT, integer
from wnchl.tasks.base import Task, register_task
from wnchl.tasks.vsr import signals
from wnchl.tasks.vsr.env import DT, EPISODE_STEPS, ITERATIONS, SUBSTEPS, VSREnv
from wnchl.tasks.vsr.fitness import DisplacementFitness
from wnchl.tasks.vsr.phasesin import PhaseSin, is_baseline, make_baseline
from wnchl.tasks.vsr.robot import LEVELS, RobotSpec, make_robot, preset_robot
from wnchl.tasks.vsr.terrain import parse_terrain

FIXED_ETA = 0.1
VALIDATION_TERRAINS = tuple(f"hilly-3-30-{i}" for i in range(5))
TERRAIN_MODES = ("train", "validation")

__all__ = [
    "DisplacementFitness",
    "PhaseSin",
    "RobotSpec",
    "VALIDATION_TERRAINS",
    "VSREnv",
    "is_baseline",
    "make_baseline",
    "make_robot",
    "make_vsr_task",
    "preset_robot",
]


def make_vsr_task(
    name: str,
    robot: RobotSpec,
    *,
    terrain: str = "train",
    episode_steps: int = EPISODE_STEPS,
) -> Task:
    """A :class:`Task` for ``robot``: sizes ``(n, n, voxels)``, η = 0.1, displacement fitness."""
    if terrain not in TERRAIN_MODES:
        parse_terrain(terrain)  # raises a clear WnchlError on a bad name
    steps = integer("episode_steps", episode_steps, lo=1, hi=MAX_INT, error=WnchlError)
    n = robot.n_inputs

    def env_factory(seed: int | None) -> VSREnv:
        return VSREnv(robot, terrain=terrain, seed=seed, episode_steps=steps)

    return Task(
        name=name,
        sizes=(n, n, robot.n_voxels),
        fixed_eta=FIXED_ETA,
        env_factory=env_factory,
        fitness_factory=DisplacementFitness,
        max_steps=steps,
        dt=DT,
        options={
            **robot.describe(),
            "terrain": terrain,
            "episode_steps": steps,
            "substeps": SUBSTEPS,
            "iterations": ITERATIONS,
        },
        observations=signals.observations(robot),
        actions=signals.actions(robot),
        fitness_unit="m",
    )


def _check_kwargs(name: str, kwargs: dict[str, Any], allowed: tuple[str, ...]) -> None:
    bad = sorted(set(kwargs) - set(allowed))
    if bad:
        raise WnchlError(f"task {name!r}: unknown option(s) {bad} (known: {list(allowed)})")


def _preset_factory(name: str, **kwargs: Any) -> Task:
    _check_kwargs(name, kwargs, ("terrain", "episode_steps"))
    _, body, level = name.split("-")
    return make_vsr_task(name, preset_robot(body, level), **kwargs)


def _custom_factory(name: str, **kwargs: Any) -> Task:
    _check_kwargs(name, kwargs, ("shape", "sensors", "terrain", "episode_steps"))
    if "shape" not in kwargs or "sensors" not in kwargs:
        raise WnchlError("task 'vsr' needs shape=... and sensors=... (see docs/vsr.md)")
    robot = make_robot(kwargs.pop("shape"), kwargs.pop("sensors"))
    return make_vsr_task(name, robot, **kwargs)


for _body in ("worm", "biped"):
    for _level in LEVELS:
        register_task(f"vsr-{_body}-{_level}", _preset_factory)
register_task("vsr", _custom_factory)
