"""ES section: parallel efficiency of one generation (2 workers vs 1), evaluations per
second per preset, and (opt-in, slow) the learning baseline table.

Efficiency = t(1 worker) / (2 · t(2 workers)) for the same population and seeds,
measured side by side in this run; target >= 0.85. The learning table (ES1, 20
generations, NcHL vs HL, median of 3 seeds) takes tens of minutes: set
``WNCHL_BENCH_LEARNING=1`` to run it.
"""

from __future__ import annotations

import os
import tempfile
import time

import numpy as np

from bench.common import Row

PRESETS = ("vsr-worm-high", "ant-medium")
POP = 20


def _available() -> list[str]:
    from wnchl.tasks.base import task_names

    names = task_names()
    return [p for p in PRESETS if p in names]


def _generation_time(preset: str, workers: int, genomes: np.ndarray) -> tuple[float, int]:
    from wnchl.evaluate import EvalSpec, evaluate_population
    from wnchl.parallel import make_backend

    spec = EvalSpec(task=preset, model="nchl")
    backend = make_backend("process", spec, workers)
    try:
        evaluate_population(backend, genomes[:workers], seed=0, generation=0, episodes=1)  # warm
        t0 = time.perf_counter()
        _, steps, _ = evaluate_population(backend, genomes, seed=0, generation=0, episodes=1)
        return time.perf_counter() - t0, steps
    finally:
        backend.close()


def _efficiency_rows() -> list[Row]:
    import wnchl

    rows = []
    for preset in _available():
        task = wnchl.make_task(preset)
        dim = wnchl.genome_size("nchl", task.sizes, task.fixed_eta is not None)
        genomes = np.random.default_rng(0).uniform(-1, 1, (POP, dim))
        t1, steps = _generation_time(preset, 1, genomes)
        t2, _ = _generation_time(preset, 2, genomes)
        eff = t1 / (2 * t2)
        print(f"{preset}: 1 worker {t1:.2f} s, 2 workers {t2:.2f} s per generation of {POP} "
              f"({steps} env steps); efficiency {eff:.2f}", flush=True)
        rows += [
            Row("es", f"{preset} parallel efficiency 2 vs 1", eff, "", ">= 0.85", eff >= 0.85),
            Row("es", f"{preset} evaluations/s (1 worker)", POP / t1, "eval/s"),
            Row("es", f"{preset} evaluations/s (2 workers)", POP / t2, "eval/s"),
            Row("es", f"{preset} env steps/s (2 workers)", steps / t2, "step/s"),
        ]
    if not rows:
        print("no physics preset registered: nothing to measure")
    return rows


def _learning_rows(gens: int = 20, seeds: tuple[int, ...] = (0, 1, 2)) -> list[Row]:
    from wnchl.train import make_config, train

    rows = []
    table = []
    for preset in _available():
        for model in ("nchl", "hl"):
            best = []
            for seed in seeds:
                with tempfile.TemporaryDirectory() as d:
                    cfg = make_config(dict(task=preset, model=model, es="es1", gens=gens,
                                           seed=seed, workers=2, out=d))
                    best.append(train(cfg, progress="off").best_fitness)
            med = float(np.median(best))
            table.append((preset, model, med, best))
            rows.append(Row("es", f"{preset} {model} ES1 {gens} gens best (median)", med))
    print(f"\n{'preset':<16} {'model':<6} {'median best':>12}  seeds")
    for preset, model, med, best in table:
        print(f"{preset:<16} {model:<6} {med:12.3f}  {', '.join(f'{b:.3f}' for b in best)}")
    return rows


def run() -> list[Row]:
    rows = _efficiency_rows()
    if os.environ.get("WNCHL_BENCH_LEARNING") == "1":
        rows += _learning_rows()
    else:
        print("(learning table skipped: set WNCHL_BENCH_LEARNING=1 to run it, ~tens of minutes)")
    return rows
