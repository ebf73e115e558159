"""Every random draw of a run, derived from an explicit seed and a key.

A draw is keyed by (run seed, stream, generation, index, ...). Stream tags keep the
draws of different purposes independent of each other, so a run's history does not
depend on the number of workers, the backend, or how often it was interrupted.
"""

from __future__ import annotations

import numpy as np

STREAM_INIT = 0  # a strategy's initial mean / population
STREAM_NOISE = 1  # a generation's search noise
STREAM_EPISODE = 2  # training episode seeds (generation, genome index, episode)
STREAM_EVAL = 3  # the test rollouts of ``wnchl eval``
STREAM_TEST = 4  # held-out test episodes of the learning study (never used in training)
STREAM_VALIDATION = 5  # validation episodes of ``wnchl pick`` (apart from all the above)


def rng_for(seed: int, stream: int, *keys: int) -> np.random.Generator:
    """A fresh Generator seeded by (seed, stream, *keys): same inputs, same draws."""
    return np.random.Generator(np.random.PCG64(np.random.SeedSequence([seed, stream, *keys])))


def seed_for(seed: int, stream: int, *keys: int) -> int:
    """A 31-bit integer seed derived from (seed, stream, *keys) (for env.reset)."""
    ss = np.random.SeedSequence([seed, stream, *keys])
    return int(ss.generate_state(1, dtype=np.uint32)[0] >> 1)
