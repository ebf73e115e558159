"""The task envs as registered Gymnasium environments, for SB3, CleanRL, EvoTorch, ...

``import wnchl`` registers (:func:`register_envs`, run as soon as gymnasium is imported,
before or after wnchl):

- ``wnchl/AntBulletEnv-v0``: :class:`~wnchl.tasks.ant.AntEnv` (one env for ``ant-medium``
  and ``ant-high``: they differ by their net only); kwargs ``max_steps`` (1000),
  ``render_mode``;
- ``wnchl/VSR-<shape>-<sensors>-v0`` for the six presets (``wnchl/VSR-worm-high-v0``,
  ``wnchl/VSR-biped-low-v0``, ...): :class:`~wnchl.tasks.vsr.env.VSREnv`; kwargs
  ``terrain`` (``"train"``, ``"validation"``, ``"flat"``, ``"hilly-H-W-SEED"``),
  ``episode_steps`` (3600 = 60 s), ``render_mode``.

The entry points are strings, so registering imports neither pybullet nor pymunk. The
envs truncate their own episodes (no TimeLimit wrapper); ``info`` holds what the task's
fitness reads (the Ant's ``progress``, the VSR's ``x``), so a learner's return (the sum
of rewards) is the env's own reward, not the paper's fitness.
"""

from __future__ import annotations

from typing import Any

NAMESPACE = "wnchl"
ANT_ID = "wnchl/AntBulletEnv-v0"
VSR_PRESETS = tuple(
    (body, level) for body in ("worm", "biped") for level in ("low", "medium", "high")
)
VSR_IDS = tuple(f"wnchl/VSR-{body}-{level}-v0" for body, level in VSR_PRESETS)
ENV_IDS = (ANT_ID, *VSR_IDS)


def make_ant_env(*, max_steps: int = 1000, render_mode: str | None = None) -> Any:
    from wnchl.errors import WnchlError
    from wnchl.limits import MAX_INT, integer
    from wnchl.tasks.ant import AntEnv

    # The checks make_task does: max_steps=0 truncated every step, a str was coerced.
    steps = integer(f"{ANT_ID}: max_steps", max_steps, lo=1, hi=MAX_INT, error=WnchlError)
    return AntEnv(max_steps=steps, render_mode=render_mode)


def make_vsr_env(
    *,
    body: str,
    sensors: str,
    terrain: str = "train",
    episode_steps: int = 3600,
    render_mode: str | None = None,
) -> Any:
    from wnchl.errors import WnchlError
    from wnchl.limits import MAX_INT, integer
    from wnchl.tasks.vsr import TERRAIN_MODES, VSREnv, parse_terrain, preset_robot

    name = f"wnchl/VSR-{body}-{sensors}-v0"
    if not isinstance(terrain, str):
        raise WnchlError(f"{name}: terrain must be a string, got {terrain!r}")
    if terrain not in TERRAIN_MODES:
        parse_terrain(terrain)  # a clear error on a bad name
    steps = integer(f"{name}: episode_steps", episode_steps, lo=1, hi=MAX_INT, error=WnchlError)
    return VSREnv(
        preset_robot(body, sensors),
        terrain=terrain,
        episode_steps=steps,
        render_mode=render_mode,
    )


def register_envs(gymnasium: Any = None) -> None:
    """Register :data:`ENV_IDS` (again is a no-op)."""
    if gymnasium is None:
        import gymnasium
    have = gymnasium.envs.registration.registry
    if ANT_ID not in have:
        gymnasium.register(id=ANT_ID, entry_point=f"{__name__}:make_ant_env")
    for (body, level), env_id in zip(VSR_PRESETS, VSR_IDS, strict=True):
        if env_id not in have:
            gymnasium.register(
                id=env_id,
                entry_point=f"{__name__}:make_vsr_env",
                kwargs={"body": body, "sensors": level},
            )
