"""Memory: what HL / NcHL / WNcHL (M_w = 2) need to store, for the 8 networks of Table 1.

For every network × model:

- the paper's Table 1 (parameters to optimize) beside our count (``wnchl.nets``);
- values to store and bytes (float32): HL W + 5W, NcHL W + 5N, WNcHL 5N + M_w·N;
- the measured host export (``wnchl.export``): rule table bytes (const, flash) and
  ``sizeof`` of the state struct (RAM), plus the host object's text size;
- per microcontroller target (``wnchl.targets``, when its toolchains are installed):
  the controller's own flash / RAM in a minimal firmware and whether it fits the chip.

The rule values are random (sizes do not depend on them); W0 = 0, so no initial
weight table is stored (the paper's RQ2 setting). The budget does not change
this experiment, except ``tiny``, which measures only the smallest network.

Output in ``OUT/memory/``: ``memory.md``, ``memory.json``, ``memory.png``.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from wnchl.experiments import plots
from wnchl.experiments.common import Budget, Execution, md_table, write_json, write_report
from wnchl.nets import PAPER_NETS, PAPER_TABLE1, Net, param_counts

TARGET_NAMES = ("cortex-m4", "cortex-m0plus", "atmega328p", "atmega2560")
CHIPS = ("atmega328p", "atmega2560", "cortex-m4")  # drawn as RAM / flash lines in memory.png


@dataclass(frozen=True)
class Settings:
    tasks: tuple[str, ...] = tuple(PAPER_NETS)  # network names (= task presets)
    models: tuple[str, ...] = ("hl", "nchl", "wnchl")
    mw: int = 2
    dtype: str = "float32"
    targets: tuple[str, ...] = TARGET_NAMES
    seed: int = 0


LABEL = {"hl": "HL", "nchl": "NcHL", "wnchl": "WNcHL"}


def available_targets(names: tuple[str, ...]) -> tuple[list[Any], str]:
    """Targets whose toolchain is installed, and a note on the others."""
    from wnchl import targets as tg

    ready: list[Any] = []
    missing: list[Any] = []
    for n in names:
        t = tg.get_target(n)
        (missing if t.missing() else ready).append(t)
    note = ""
    if missing:
        note = "targets skipped (toolchain missing): " + ", ".join(
            f"{t.name} (needs {', '.join(t.missing())})" for t in missing
        )
    return ready, note


def measure_one(name: str, model: str, settings: Settings, targets: list[Any]) -> dict[str, Any]:
    """Counts, host export report and per-target sizes of one network × model."""
    import wnchl
    from wnchl.codegen.generate import generate
    from wnchl.export import memory_report, to_cmodel

    sizes, eta = PAPER_NETS[name]
    net = Net(sizes)
    rows = net.n_synapses if model == "hl" else net.n_neurons
    rules = np.random.default_rng(settings.seed).uniform(-1, 1, (rows, 5))
    mw = settings.mw if model == "wnchl" else None
    pol = wnchl.make_policy(model, sizes, rules, mw=mw, eta=eta)
    cm = to_cmodel(pol, name=f"{model}_{name.replace('-', '_')}", dtype=settings.dtype)
    src = generate(cm)
    rep = memory_report(cm, src, measure=True)
    from dataclasses import replace

    from wnchl.targets.boards import state_bytes_on

    q7 = state_bytes_on(replace(cm, activation_dtype="int8"), "avr")
    pc = param_counts(sizes, eta is not None, name=name, mw=settings.mw)
    out: dict[str, Any] = {
        "network": name,
        "model": LABEL[model] + (f" M_w={mw}" if mw else ""),
        "sizes": list(sizes),
        "neurons": net.n_neurons,
        "synapses": net.n_synapses,
        "optimize_paper": PAPER_TABLE1[name][0 if model == "hl" else 1],
        "optimize_ours": pc.hl if model == "hl" else pc.nchl_effective,
        "paper_values": rep.paper_values,
        "paper_bytes": rep.paper_bytes,
        "rule_bytes": rep.rule_bytes,
        "state_bytes": rep.state_bytes,
        "state_bytes_expected": rep.state_bytes_expected,
        "state_bytes_q7_avr": q7,  # the state with Q7 activations, as AVR packs it
        "host_text": rep.host_text,
        "export_note": rep.note,
        "targets": {},
    }
    for t in targets:
        from wnchl import targets as tg

        try:
            ts = tg.measure(cm, t)
            out["targets"][t.name] = {
                "flash": ts.controller_flash,
                "ram": ts.controller_ram,
                "fits": ts.fits,
                "board": ts.board,
            }
        except Exception as exc:  # noqa: BLE001 - a build that fails is a result (too big)
            msg = str(exc).splitlines()[0][:160] if str(exc) else type(exc).__name__
            out["targets"][t.name] = {"flash": None, "ram": None, "fits": False, "error": msg}
    return out


def _kb(b: int | None) -> str:
    return "-" if b is None else f"{b / 1000:.1f}"


def run(budget: Budget, out: Path, ex: Execution, settings: Settings = Settings()) -> Path:
    """Measure every network × model; returns the report path."""
    t0 = time.perf_counter()
    res_dir = Path(out) / "memory"
    nets = settings.tasks[:1] if budget.name == "tiny" else settings.tasks
    targets, note = available_targets(settings.targets)
    ex.say(
        f"memory: {len(nets)} networks x {len(settings.models)} models, targets: "
        f"{', '.join(t.name for t in targets) or 'none'}"
    )
    rows = []
    ex.tracker.start(len(nets) * len(settings.models), desc="memory", unit="export")
    for name in nets:
        for model in settings.models:
            r = measure_one(name, model, settings, targets)
            ex.tracker.update(1)
            ex.say(
                f"  {name} {r['model']}: {r['paper_bytes']} B to store, rules "
                f"{r['rule_bytes']} B, state {r['state_bytes']} B"
            )
            rows.append(r)
    write_json(
        res_dir / "memory.json",
        {"rows": rows, "targets_note": note, "dtype": settings.dtype, "mw": settings.mw},
    )
    from wnchl import targets as tg

    chips = [tg.get_target(n) for n in CHIPS]
    plots.memory_bars(rows, res_dir / "memory.png", chips)
    table1 = md_table(
        ["network", "sizes", "HL (paper)", "HL (ours)", "NcHL (paper)", "NcHL (ours)"],
        [
            [
                n,
                "-".join(map(str, PAPER_NETS[n][0])),
                *(
                    v
                    for m in ("HL", "NcHL")
                    for v in next(
                        (r["optimize_paper"], r["optimize_ours"])
                        for r in rows
                        if r["network"] == n and r["model"] == m
                    )
                ),
            ]
            for n in nets
            if {"hl", "nchl"} <= set(settings.models)
        ],
    )
    headers = [
        "network",
        "model",
        "values to store",
        "kB to store",
        "export rules kB",
        "export state kB (sizeof)",
        "host text kB",
    ]
    for t in targets:
        headers += [f"{t.name} flash kB", f"{t.name} RAM kB"]
    body = []
    for r in rows:
        row = [
            r["network"],
            r["model"],
            r["paper_values"],
            _kb(r["paper_bytes"]),
            _kb(r["rule_bytes"]),
            _kb(r["state_bytes"]),
            _kb(r["host_text"]),
        ]
        for t in targets:
            d = r["targets"].get(t.name, {})
            if d.get("flash") is not None:
                row += [_kb(d["flash"]) + ("" if d.get("fits") else " ✗"), _kb(d.get("ram"))]
            else:  # refused before or by the linker: the controller exceeds the chip
                err = d.get("error", "")
                too_big = any(k in err for k in ("not within region", "overflow", "not fit"))
                row += ["✗ too big" if too_big else "build failed", "-"]
        body.append(row)
    sections = [
        "## Parameters to optimize (Table 1)",
        "",
        "Ours counts the genome (effective parameters): an input neuron has no B and an output "
        "neuron no A; with η fixed (VSR) NcHL evolves 4N - n_0 - n_L values. The paper counts "
        "3N + n_L for VSR and 5N for Ant.",
        "",
        table1,
        f"## Memory ({settings.dtype}, M_w = {settings.mw}, W0 = 0)",
        "",
        "'values to store' is the paper's count (HL W+5W, NcHL W+5N, WNcHL 5N+M_w·N). The "
        "export columns are measured: the rule table as compiled (HL: η folded into A-D; NcHL / "
        "WNcHL: effective entries only) and sizeof of the state struct (weights or window "
        "+ an N-value scratch). "
        "Target columns: the controller's own flash / RAM in a minimal firmware "
        "(✗ = the whole firmware does not fit the chip; ✗ too big = not even built: the "
        "state or the sections exceed the chip's RAM or flash).",
        "",
        md_table(headers, body),
        note,
        "",
        "![memory](memory.png)",
        "",
        "memory.png: the state (left, RAM) and the rule tables (right, flash) as measured, "
        "float32, log scale, against the RAM and flash of real chips (dashed lines); dots: "
        "the state with Q7 (int8) stored activations as AVR packs it. A model fits a chip "
        "when both its bars are under that chip's lines (plus code, stack and the rest of "
        "the firmware: `wnchl export --target`).",
        "",
    ]
    return write_report(
        res_dir / "memory.md",
        "Memory of HL / NcHL / WNcHL exports",
        budget,
        sections,
        time.perf_counter() - t0,
    )
