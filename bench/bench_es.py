"""ES section: parallel efficiency of one generation (2 workers vs 1), evaluations per
second per preset, and (opt-in, slow) the learning baseline table.

Efficiency = t(1 worker) / (2 · t(2 workers)) for the same population and seeds,
measured side by side in this run (interleaved rounds, medians); target >= 0.85. It is
split into the hardware's share (one episode alone vs the same episode on both cores at
once) and the pool's (the rest). The learning table (ES1, 20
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


ROUNDS = 3


def _efficiency_rows() -> list[Row]:
    """Per preset, interleaved rounds of: a generation on 1 worker, the same on 2 workers,
    and one genome's episode alone on 1 worker vs the same episode on both workers at
    once (the hardware's share: 2 busy cores are slower than 1, whatever the pool does)."""
    import wnchl
    from wnchl.evaluate import EvalSpec, evaluate_population
    from wnchl.parallel import make_backend

    rows = []
    clock = time.perf_counter
    for preset in _available():
        task = wnchl.make_task(preset)
        dim = wnchl.genome_size("nchl", task.sizes, task.fixed_eta is not None)
        genomes = np.random.default_rng(0).uniform(-1, 1, (POP, dim))
        spec = EvalSpec(task=preset, model="nchl")
        one, two = make_backend("process", spec, 1), make_backend("process", spec, 2)
        # The episode used for the hardware share: genome 0's, run once or twice at once.
        g0, s0 = genomes[:1], [[0]]
        t: dict[str, list[float]] = {"1 worker": [], "2 workers": [], "alone": [], "pair": []}
        try:
            evaluate_population(two, genomes[:2], seed=0, generation=0, episodes=1)  # warm
            evaluate_population(one, genomes[:1], seed=0, generation=0, episodes=1)
            for _ in range(ROUNDS):
                for key, backend in (("1 worker", one), ("2 workers", two)):
                    t0 = clock()
                    _, steps, _ = evaluate_population(
                        backend, genomes, seed=0, generation=0, episodes=1
                    )
                    t[key].append(clock() - t0)
                t0 = clock()
                one.evaluate(g0, s0)
                t["alone"].append(clock() - t0)
                t0 = clock()
                two.evaluate(np.concatenate([g0, g0]), s0 + s0)
                t["pair"].append(clock() - t0)
        finally:
            one.close()
            two.close()
        m = {k: float(np.median(v)) for k, v in t.items()}
        eff = m["1 worker"] / (2 * m["2 workers"])
        hw = m["alone"] / m["pair"]
        print(
            f"{preset}: 1 worker {m['1 worker']:.2f} s, 2 workers {m['2 workers']:.2f} s per "
            f"generation of {POP} ({steps} env steps); efficiency {eff:.2f}; one episode "
            f"alone {m['alone']:.2f} s, two at once {m['pair']:.2f} s (hardware {hw:.2f})",
            flush=True,
        )
        rows += [
            Row("es", f"{preset} parallel efficiency 2 vs 1", eff, "", ">= 0.85", eff >= 0.85),
            Row("es", f"{preset} hardware share: 1 episode alone / 2 at once", hw),
            Row("es", f"{preset} pool share: efficiency / hardware share", eff / hw),
            Row("es", f"{preset} evaluations/s (1 worker)", POP / m["1 worker"], "eval/s"),
            Row("es", f"{preset} evaluations/s (2 workers)", POP / m["2 workers"], "eval/s"),
            Row("es", f"{preset} env steps/s (2 workers)", steps / m["2 workers"], "step/s"),
        ]
    if not rows:
        print("no physics preset registered: nothing to measure")
    return rows


LEARN_GENS, LEARN_POP, LEARN_SEEDS, RESCORE = 10, 20, (0, 1, 2), 5


def _rescore_task(preset: str):
    """Held-out scoring: the VSR validation terrains hilly-3-30-0..4; Ant fresh seeds."""
    from wnchl.tasks import make_task

    if preset.startswith("vsr"):
        return make_task(preset, terrain="validation"), list(range(RESCORE))
    return make_task(preset), list(range(10_000, 10_000 + RESCORE))


def _learning_rows() -> list[Row]:
    """NcHL vs HL after a fixed small budget: the baseline later work must beat.

    ES1, population 20, 10 generations, 1 episode per evaluation, 3 seeds. Reported:
    the median over seeds of the training best (the elite's own, lucky, score) and of
    the best policy's mean over 5 held-out episodes (VSR: validation terrains).
    """
    from wnchl.evaluate import evaluate_policy
    from wnchl.policy import load_policy
    from wnchl.train import make_config, train

    rows = []
    table = []
    for preset in _available():
        task, seeds = _rescore_task(preset)
        for model in ("nchl", "hl"):
            best, held = [], []
            for seed in LEARN_SEEDS:
                with tempfile.TemporaryDirectory() as d:
                    cfg = make_config(
                        dict(
                            task=preset,
                            model=model,
                            es="es1",
                            gens=LEARN_GENS,
                            pop=LEARN_POP,
                            seed=seed,
                            workers=2,
                            out=d,
                        )
                    )
                    res = train(cfg, progress="off")
                    best.append(res.best_fitness)
                    pol = load_policy(res.run_dir / "best.policy")
                    held.append(float(np.mean(evaluate_policy(pol, task, seeds, workers=2))))
            med, med_held = float(np.median(best)), float(np.median(held))
            table.append((preset, model, med, med_held, held))
            label = f"{preset} {model} ES1 {LEARN_POP}x{LEARN_GENS}"
            rows.append(Row("es", f"{label} train best (median)", med))
            rows.append(Row("es", f"{label} held-out mean (median)", med_held))
    print(f"\n{'preset':<16} {'model':<6} {'train best':>11} {'held-out':>9}  held-out per seed")
    for preset, model, med, med_held, held in table:
        print(
            f"{preset:<16} {model:<6} {med:11.3f} {med_held:9.3f}  "
            f"{', '.join(f'{b:.3f}' for b in held)}"
        )
    return rows


def run() -> list[Row]:
    rows = _efficiency_rows()
    if os.environ.get("WNCHL_BENCH_LEARNING") == "1":
        rows += _learning_rows()
    else:
        print("(learning table skipped: set WNCHL_BENCH_LEARNING=1 to run it, ~15 minutes)")
    return rows
