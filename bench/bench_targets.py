"""Microcontroller targets: flash / RAM / stack from the cross toolchains, cost per step
on the emulators, and the fitness cost of stored-activation formats (closed loop, Python).

Every run replays a recorded observation sequence from a real simulator episode
(pybullet Ant / pymunk VSR, driven by the same policy in Python), embedded as a
constant table in the firmware. The ATmega328P's 32 kB hold fewer steps than the
other chips (and simavr simulates ~10 M cycles/s), so its replays are short (STEPS_AVR).
Rules are random (U(-1, 1), seed 0): memory and cost do not depend on their values.

``python -m bench targets`` prints the rows; ``python -m bench.bench_targets`` prints the
README / docs/targets.md tables (``--runs``: only the cost per step, ``--json``: raw data).
"""

from __future__ import annotations

import sys

import numpy as np
from wnchl.codegen.generate import layout

import wnchl
from bench.common import Row
from wnchl import targets as T
from wnchl.checks.on_target import record_observations, verify_on_target
from wnchl.export import to_cmodel
from wnchl.tasks.base import make_task

SECTION = "targets"
STEPS_ARM = 200
STEPS_AVR = 20  # ant-high: 20 x ~4 M cycles; ant-medium / VSR get the same for symmetry
TASKS = {"ant-high": "ant", "ant-medium": "ant", "vsr-biped-high": "vsr"}


def _policy(model: str, task: str, mw: int | None = 2):
    t = make_task(task)
    sizes = tuple(t.sizes)
    net = wnchl.nets.Net(sizes)
    rows = net.n_synapses if model == "hl" else net.n_neurons
    rules = np.random.default_rng(0).uniform(-1, 1, (rows, 5))
    return wnchl.make_policy(
        model, sizes, rules, mw=mw if model == "wnchl" else None, eta=t.fixed_eta, task=task
    )


def size_row(model: str, task: str, target: str, adt: str) -> dict:
    """Sizes of one export on one target, or how far it misses."""
    p = _policy(model, task)
    cm = to_cmodel(p, name=f"b_{model}", activation_dtype=adt)
    out = dict(model=model, task=task, target=target, adt=adt)
    try:
        ts = T.measure(cm, target)
    except T.TargetError as exc:  # too big even to compile (AVR's 16-bit sizes)
        lay = layout(cm)
        state = lay.state_bytes(4, {"int8": 1, "int16": 2}.get(adt), packed=True)
        out.update(
            flash=None, ram=state, fits=False, over_ram=state - T.TARGETS[target].ram, note=str(exc)
        )
        return out
    out.update(
        flash=ts.firmware_flash,
        ram=ts.ram_needed,
        ctrl_flash=ts.controller_flash,
        ctrl_ram=ts.controller_ram,
        state=ts.state_bytes,
        stack=ts.stack_estimate,
        fits=ts.fits,
        flash_avail=ts.flash_available,
        ram_avail=ts.ram_available,
        over_ram=(ts.ram_needed - ts.ram_available) if ts.ram_available else 0,
        over_flash=(ts.firmware_flash - ts.flash_available) if ts.flash_available else 0,
    )
    return out


def run_row(model: str, task: str, target: str, adt: str, steps: int) -> dict:
    p = _policy(model, task)
    obs = record_observations(p, task, steps=steps, seed=0, activation_dtype=adt)
    chk = verify_on_target(
        p,
        target,
        observations=obs,
        name=f"r_{model}",
        activation_dtype=adt,
        rec_source=f"{task} seed 0",
    )
    tg = T.TARGETS[target]
    period = T.CONTROL_PERIOD[TASKS[task]]
    out = dict(
        model=model,
        task=task,
        target=target,
        adt=adt,
        steps=chk.steps,
        cost=chk.cost_median,
        cost_max=chk.cost_max,
        unit=chk.cost_unit,
        max_abs=chk.max_abs_vs_python,
        equal=chk.equal_fraction_vs_python,
        bits_host=chk.bits_equal_host,
        passed=chk.passed,
        stack=chk.stack_used,
    )
    if chk.cost_unit == "cycles" and tg.clock_hz:
        ms = 1e3 * chk.cost_max / tg.clock_hz
        out.update(ms=ms, rate_ok=ms <= 1e3 * period, period_ms=1e3 * period)
    return out


def fitness_cost(
    policy_path: str | None, task: str = "ant-medium", episodes: int = 3, max_steps: int = 200
) -> list[dict]:
    """Closed-loop Python fitness of a trained policy per stored-activation format."""
    from wnchl.tasks.runner import rollout

    if policy_path is None:
        return []
    p = wnchl.load_policy(policy_path)
    t = make_task(task)
    rows = []
    for adt in ("float", "int16", "int8"):
        for dt in (np.float64, np.float32):
            if adt != "float" and dt == np.float64:
                continue
            f = [
                rollout(p.controller(dt, activation_dtype=adt), t, seed=s, max_steps=max_steps)
                for s in range(episodes)
            ]
            rows.append(
                dict(
                    adt=adt,
                    dtype=np.dtype(dt).name,
                    fitness=float(np.mean(f)),
                    per_episode=[float(x) for x in f],
                )
            )
    return rows


def collect(policy_path: str | None = None) -> dict:
    sizes = []
    for model in ("wnchl", "nchl", "hl"):
        for target, adt in (
            ("cortex-m4", "float"),
            ("cortex-m0plus", "float"),
            ("atmega328p", "int8"),
            ("atmega328p", "float"),
            ("atmega2560", "int8"),
        ):
            for task in ("ant-high", "ant-medium", "vsr-biped-high"):
                sizes.append(size_row(model, task, target, adt))
    return dict(sizes=sizes, runs=collect_runs(), fitness=fitness_cost(policy_path))


# (model, task, target, stored activations, steps): the cost-per-step table.
RUNS = [
    ("wnchl", "ant-high", "cortex-m4", "float", STEPS_ARM),
    ("wnchl", "ant-high", "cortex-m0plus", "float", STEPS_ARM),
    ("wnchl", "ant-high", "atmega328p", "int8", STEPS_AVR),
    ("wnchl", "ant-medium", "atmega328p", "int8", STEPS_AVR),
    ("wnchl", "vsr-biped-high", "atmega328p", "int8", STEPS_AVR),
    ("wnchl", "vsr-biped-high", "atmega328p", "float", STEPS_AVR),
    ("nchl", "vsr-biped-high", "cortex-m4", "float", STEPS_ARM),
    ("nchl", "vsr-biped-high", "cortex-m0plus", "float", STEPS_ARM),
    ("nchl", "vsr-biped-high", "atmega2560", "float", STEPS_AVR),
    ("hl", "vsr-biped-high", "atmega2560", "float", STEPS_AVR),
]


def collect_runs() -> list[dict]:
    return [run_row(*r) for r in RUNS]


def run() -> list[Row]:
    data = collect()
    rows = []
    for s in data["sizes"]:
        if s["model"] == "wnchl" and s["task"] == "ant-high":
            rows.append(
                Row(
                    SECTION,
                    f"ant-high WNcHL M_w=2 {s['target']} {s['adt']}: RAM incl. stack",
                    s["ram"],
                    "B",
                    ok=bool(s["fits"]),
                )
            )
            if s["target"] == "cortex-m4":
                rows.append(
                    Row(
                        SECTION,
                        "ant-high WNcHL M_w=2 cortex-m4 float32: controller RAM",
                        s["ctrl_ram"],
                        "B",
                        "<= 5 kB",
                        s["ctrl_ram"] <= 5120,
                    )
                )
    for r in data["runs"]:
        rows.append(
            Row(
                SECTION,
                f"{r['task']} {r['model']} {r['target']} {r['adt']}: {r['unit']}/step",
                r["cost"],
                r["unit"],
                ok=r["passed"],
            )
        )
        if "ms" in r:
            rows.append(
                Row(
                    SECTION,
                    f"{r['task']} {r['model']} {r['target']} {r['adt']}: ms/step at 16 MHz",
                    r["ms"],
                    "ms",
                    f"<= {r['period_ms']:.1f}",
                    r["rate_ok"],
                )
            )
    return rows


def _fmt(v, unit=" B"):
    return "—" if v is None else f"{v:,}{unit}".replace(",", " ")


def _pct(v: float | None) -> str:
    return "—" if v is None else f"{100 * v:.1f}%"


def markdown(data: dict) -> str:
    out = [
        "| model | task | target | activations | flash (firmware) | RAM incl. stack "
        "| controller's own flash / RAM | fits? |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for s in data["sizes"]:
        if s.get("flash") is None:
            verdict = f"no: state alone {_fmt(s['ram'])}, {_fmt(s['over_ram'])} over"
            own = "—"
        else:
            own = f"{_fmt(s['ctrl_flash'])} / {_fmt(s['ctrl_ram'])}"
            if s["fits"]:
                verdict = "yes"
            else:
                parts = []
                if s["over_ram"] > 0:
                    parts.append(f"RAM {_fmt(s['over_ram'])} over")
                if s["over_flash"] > 0:
                    parts.append(f"flash {_fmt(s['over_flash'])} over")
                verdict = "no: " + ", ".join(parts)
        out.append(
            f"| {s['model']} | {s['task']} | {s['target']} | {s['adt']} | "
            f"{_fmt(s.get('flash'))} | {_fmt(s['ram'])} | {own} | {verdict} |"
        )
    out += [
        "",
        "| task | model | target | activations | steps replayed | cost / step (median) "
        "| worst step | control period | rate met? | max abs dev. vs Python | equal "
        "| bit-equal to host build |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in data["runs"]:
        worst = f"{r['ms']:.1f} ms" if "ms" in r else f"{r['cost_max']:.0f} {r['unit']}"
        rate = ("yes" if r["rate_ok"] else "no") if "ms" in r else "—"
        per = f"{r['period_ms']:.1f} ms" if "ms" in r else "—"
        out.append(
            f"| {r['task']} | {r['model']} | {r['target']} | {r['adt']} | {r['steps']} | "
            f"{r['cost']:,.0f} {r['unit']} | {worst} | {per} | {rate} | "
            f"{r['max_abs']:.2e} | {100 * r['equal']:.0f}% | "
            f"{_pct(r.get('bits_host'))} |".replace(",", " ")
        )
    if data["fitness"]:
        out += [
            "",
            "| stored activations | dtype | mean fitness | per episode |",
            "|---|---|---|---|",
        ]
        for f in data["fitness"]:
            out.append(
                f"| {f['adt']} | {f['dtype']} | {f['fitness']:.3f} | "
                f"{', '.join(f'{x:.3f}' for x in f['per_episode'])} |"
            )
    return "\n".join(out)


if __name__ == "__main__":
    import json

    pol = None
    if "--policy" in sys.argv:
        pol = sys.argv[sys.argv.index("--policy") + 1]
    # --runs: only the cost-per-step table (minutes instead of the whole size grid)
    d = dict(sizes=[], runs=collect_runs(), fitness=[]) if "--runs" in sys.argv else collect(pol)
    if "--json" in sys.argv:
        print(json.dumps(d, indent=1, default=float))
    print(markdown(d))
