"""Sane bounds on what an argument, a flag or a file may ask for, and the checks.

A value past a bound is refused with a one-line error that names it, before it can
declare a 900 GB window, allocate a 300 TB population or fork 100 000 processes.
Every bound is far beyond what the paper or the presets use (noted beside each).
"""

from __future__ import annotations

import math
import numbers
import os

from wnchl.errors import ArgumentError, WnchlError

MAX_MW = 10_000  # window length: 10x the paper's longest (the Ant episode, 1000 steps)
MAX_SYNAPSES = 1 << 24  # 16.7 M weights (Ant "high": 40 960); an HL table of 670 MB
MAX_LAYERS = 256  # weight layers (the presets: 2 or 3)
MAX_POP = 100_000  # population (the paper: 40 and 500)
MAX_EPISODES = 1_000_000  # episodes per evaluation or per `wnchl eval`
MAX_INT = 2**63 - 1  # TOML integers are signed 64-bit: a config must read back
MAX_CONFIG_BYTES = 1 << 20  # a run config is a few hundred bytes
WORKERS_PER_CORE = 4  # local worker processes per core
MAX_RENDER_SECONDS = 3600.0  # one simulated hour of frames held in memory


def integer(
    name: str,
    value: object,
    *,
    lo: int | None = None,
    hi: int | None = None,
    why: str = "",
    error: type[WnchlError] = ArgumentError,
) -> int:
    """``value`` as an int (an int, a numpy integer or an integral float; never a bool)."""
    ok = isinstance(value, numbers.Integral) and not isinstance(value, bool)
    if isinstance(value, float) and math.isfinite(value) and value.is_integer():
        ok = True
    if not ok:
        raise error(f"{name} must be an integer, got {value!r}")
    v = int(value)  # type: ignore[call-overload]
    if (lo is not None and v < lo) or (hi is not None and v > hi):
        if hi is None or (hi == MAX_INT and lo is not None and v < lo):
            rng = f">= {lo}"
        elif hi == MAX_INT:
            rng = "< 2**63"
        elif lo is None:
            rng = f"<= {hi}"
        else:
            rng = f"in [{lo}, {hi}]"
        raise error(f"{name} must be {rng}{f' ({why})' if why else ''}, got {value!r}")
    return v


def real(name: str, value: object, *, error: type[WnchlError] = ArgumentError) -> float:
    """``value`` as a finite float (an int or a real float; never a bool or a complex)."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise error(f"{name} must be a real number, got {value!r}")
    v = float(value)
    if not math.isfinite(v):
        raise error(f"{name} must be finite, got {value!r}")
    return v


def check_mw(mw: object, name: str = "mw", error: type[WnchlError] = ArgumentError) -> int:
    why = "the WNcHL window length; 10x the paper's longest"
    return integer(name, mw, lo=1, hi=MAX_MW, why=why, error=error)


def check_seed(seed: object, name: str = "seed", error: type[WnchlError] = ArgumentError) -> int:
    return integer(name, seed, lo=0, hi=MAX_INT, error=error)


def check_net_size(sizes: tuple[int, ...]) -> None:
    """Refuse a network too big to build (validated sizes assumed)."""
    if len(sizes) - 1 > MAX_LAYERS:
        raise ArgumentError(f"sizes: {len(sizes) - 1} weight layers, more than {MAX_LAYERS}")
    w = sum(a * b for a, b in zip(sizes[:-1], sizes[1:], strict=True))
    if w > MAX_SYNAPSES:
        raise ArgumentError(
            f"sizes {'-'.join(map(str, sizes))}: {w} synapses, more than {MAX_SYNAPSES} "
            f"(the Ant 'high' net has 40960)"
        )


def cores() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except (AttributeError, OSError):  # not Linux
        return os.cpu_count() or 1


def check_workers(
    workers: object,
    name: str = "workers",
    *,
    remote: bool = False,
    error: type[WnchlError] = ArgumentError,
) -> int:
    """Local workers are capped at WORKERS_PER_CORE x the cores; a remote cluster is not."""
    if remote:
        return integer(name, workers, lo=1, hi=MAX_INT, error=error)
    cap = WORKERS_PER_CORE * cores()
    why = f"{WORKERS_PER_CORE} x the {cores()} cores of this machine; more only oversubscribe them"
    return integer(name, workers, lo=1, hi=cap, why=why, error=error)


def check_strategy_params(params: dict[str, object]) -> None:
    """Types and the population bound of ``make_strategy`` keyword arguments (the
    strategies check their own ranges)."""
    from wnchl.errors import ConfigError

    for key, value in params.items():
        if key == "elite_reeval":
            if not isinstance(value, bool):
                raise ConfigError(f"elite_reeval must be true or false, got {value!r}")
        elif key == "recommend":
            if not isinstance(value, str):
                raise ConfigError(f"recommend must be elite or mean, got {value!r}")
        elif key in ("popsize", "parents"):
            if key == "popsize":
                integer("pop", value, hi=MAX_POP, why="the paper's largest: 500", error=ConfigError)
            else:
                integer(key, value, error=ConfigError)
        else:
            real(key, value, error=ConfigError)
