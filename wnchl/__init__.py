"""wnchl: neuron-centric Hebbian controllers, trained with ES, exported as verified C.

The stable public API::

    policy = wnchl.make_policy("wnchl", (28, 128, 64, 8), rules, mw=2)
    ctrl = policy.controller(); ctrl.reset(); action = ctrl.step(obs)
    policy.save("ant.policy"); policy = wnchl.load_policy("ant.policy")
    fitness = wnchl.rollout(policy, wnchl.make_task("ant-medium"), seed=0)
"""

from wnchl.errors import ConfigError, PolicyFileError, WnchlError
from wnchl.nets import genome_size, param_counts, table1
from wnchl.policy import (
    Policy,
    batch_controller,
    convert,
    load_policy,
    make_policy,
    policy_from_genome,
)
from wnchl.tasks.base import Task, make_task, register_task, task_names
from wnchl.tasks.runner import rollout

__version__ = "0.1.0"

__all__ = [
    "ConfigError",
    "Policy",
    "PolicyFileError",
    "Task",
    "WnchlError",
    "batch_controller",
    "convert",
    "genome_size",
    "load_policy",
    "make_policy",
    "make_task",
    "param_counts",
    "policy_from_genome",
    "register_task",
    "rollout",
    "table1",
    "task_names",
]
