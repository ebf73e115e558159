"""Tasks: environments, presets and the episode runner."""

from wnchl.tasks.base import Env, Fitness, ReturnFitness, Task, make_task, register_task, task_names
from wnchl.tasks.runner import EpisodeResult, Trajectory, rollout, run_episode, run_population

__all__ = [
    "Env",
    "EpisodeResult",
    "Fitness",
    "ReturnFitness",
    "Task",
    "Trajectory",
    "make_task",
    "register_task",
    "rollout",
    "run_episode",
    "run_population",
    "task_names",
]
