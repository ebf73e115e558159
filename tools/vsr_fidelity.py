"""Compare our VSR mechanics with the Java simulator on its flat PhaseSin gaits.

    python tools/vsr_fidelity.py                 # full table (ensembles), ~3-10 min on 2 cores
    python tools/vsr_fidelity.py --quick         # main runs only (no ensembles)
    python tools/vsr_fidelity.py --write-docs    # also rewrite the table in docs/vsr.md
    python tools/vsr_fidelity.py --json out.json # our figures, machine-readable
    python tools/vsr_fidelity.py --from-json out.json --write-docs  # re-render, no rerun

Reads ``../shared/peer-data/vsr_java_gaits_flat.json`` (2D-VSR-Sim on dyn4j 3.3.0:
24 open-loop gaits ``a = sin(2π f t + φ x)``, worm and biped, 30 s, each with a
perturbation ensemble of 10 runs whose initial x is shifted by 0 … ±1e-3 m).
We run the same gaits with the same shifts and report, per gait, the distance
(centre x from the first observation, after physics step 1, to the last, 1801
steps), whether it lies inside the Java ensemble's [min, max], both ensembles'
medians and flip-overs (|mean voxel angle| > π/2 at some time); per shape the
Spearman rank correlation of the distances over the gaits (main runs, and
ensemble medians, the less chaotic figure).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from concurrent.futures import ProcessPoolExecutor

import numpy as np
from scipy.stats import spearmanr

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)
DEFAULT_JSON = os.path.join(ROOT, "..", "shared", "peer-data", "vsr_java_gaits_flat.json")
if not os.path.exists(DEFAULT_JSON):
    DEFAULT_JSON = "/work/shared/peer-data/vsr_java_gaits_flat.json"
DOC = os.path.join(ROOT, "docs", "vsr.md")
BEGIN, END = "<!-- fidelity:begin -->", "<!-- fidelity:end -->"


def _job(args: tuple[str, float, float, float]) -> tuple[float, bool]:
    from wnchl.tasks.vsr.fidelity import run_gait

    return run_gait(*args)


def measure(java: dict, quick: bool, jobs: int) -> list[dict]:
    runs = java["runs"]
    offsets = [[0.0] if quick else r["perturbation_ensemble"]["initial_x_offsets"] for r in runs]
    tasks = [
        (r["shape"], r["f"], r["phi"], o)
        for r, offs in zip(runs, offsets, strict=True)
        for o in offs
    ]
    if jobs > 1:
        with ProcessPoolExecutor(jobs) as pool:
            results = list(pool.map(_job, tasks, chunksize=4))
    else:
        results = [_job(t) for t in tasks]
    out, k = [], 0
    for r, offs in zip(runs, offsets, strict=True):
        mine = results[k : k + len(offs)]
        k += len(offs)
        ens = r["perturbation_ensemble"]
        d = [m[0] for m in mine]
        out.append(
            {
                "shape": r["shape"],
                "f": r["f"],
                "phi": r["phi"],
                "java": r["distance"],
                "java_min": ens["min"],
                "java_max": ens["max"],
                "java_median": ens["median"],
                "java_flips": ens["n_runs_flipped_over"],
                "ours": d[0],
                "ours_median": float(np.median(d)),
                "ours_min": min(d),
                "ours_max": max(d),
                "ours_flips": sum(m[1] for m in mine),
                "in_range": ens["min"] <= d[0] <= ens["max"],
            }
        )
    return out


def summary(rows: list[dict], quick: bool) -> dict[str, dict[str, float]]:
    out = {}
    for shape in ("worm", "biped"):
        rs = [r for r in rows if r["shape"] == shape]
        s = {
            "gaits": len(rs),
            "spearman_main": float(spearmanr([r["ours"] for r in rs], [r["java"] for r in rs])[0]),
            "in_range": sum(r["in_range"] for r in rs),
            "java_flips": sum(r["java_flips"] for r in rs),
            "java_2hz_mean": float(np.mean([r["java"] for r in rs if r["f"] == 2.0])),
            "ours_2hz_mean": float(np.mean([r["ours"] for r in rs if r["f"] == 2.0])),
        }
        if not quick:
            s["median_in_range"] = sum(
                r["java_min"] <= r["ours_median"] <= r["java_max"] for r in rs
            )
            s["spearman_median"] = float(
                spearmanr([r["ours_median"] for r in rs], [r["java_median"] for r in rs])[0]
            )
            s["ours_flips"] = sum(r["ours_flips"] for r in rs)
        out[shape] = s
    return out


def markdown(rows: list[dict], summ: dict, quick: bool) -> str:
    lines = [
        "| shape | f (Hz) | φ | Java (m) | Java ensemble [min, max] | ours (m) | in range |"
        + ("" if quick else " Java / ours median | flips Java / ours |"),
        "|---|---|---|---|---|---|---|" + ("" if quick else "---|---|"),
    ]
    for r in rows:
        line = (
            f"| {r['shape']} | {r['f']:g} | {r['phi']:g} | {r['java']:.2f} | "
            f"[{r['java_min']:.2f}, {r['java_max']:.2f}] | {r['ours']:.2f} | "
            f"{'yes' if r['in_range'] else 'no'} |"
        )
        if not quick:
            line += (
                f" {r['java_median']:.2f} / {r['ours_median']:.2f} |"
                f" {r['java_flips']} / {r['ours_flips']} |"
            )
        lines.append(line)
    lines.append("")
    lines.append(
        "| shape | Spearman (main runs) | Spearman (ensemble medians) | in range "
        "(main / median) | flip-overs Java / ours | mean distance at 2 Hz Java / ours (m) |"
    )
    lines.append("|---|---|---|---|---|---|")
    for shape, s in summ.items():
        med = "–" if quick else f"{s['spearman_median']:.2f}"
        flips = f"{s['java_flips']} / " + ("–" if quick else f"{s['ours_flips']}")
        inr = f"{s['in_range']}" + ("" if quick else f" / {s['median_in_range']}")
        lines.append(
            f"| {shape} | {s['spearman_main']:.2f} | {med} | {inr} of {s['gaits']} "
            f"| {flips} | {s['java_2hz_mean']:.1f} / {s['ours_2hz_mean']:.1f} |"
        )
    return "\n".join(lines)


def write_docs(table: str) -> None:
    with open(DOC, encoding="utf-8") as fh:
        text = fh.read()
    i, j = text.find(BEGIN), text.find(END)
    if i < 0 or j < i:
        raise SystemExit(f"{DOC} has no {BEGIN} … {END} block")
    text = text[: i + len(BEGIN)] + "\n" + table + "\n" + text[j:]
    from wnchl.fileio import atomic_write

    atomic_write(DOC, text.encode("utf-8"))


def main(argv: list[str]) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--java", default=DEFAULT_JSON, help="the Java results (JSON)")
    ap.add_argument("--quick", action="store_true", help="main runs only, no ensembles")
    ap.add_argument("--jobs", type=int, default=min(2, os.cpu_count() or 1))
    ap.add_argument("--write-docs", action="store_true", help="rewrite the table in docs/vsr.md")
    ap.add_argument("--json", help="write our rows and summary here")
    ap.add_argument("--from-json", help="re-render rows saved by --json instead of running")
    a = ap.parse_args(argv)
    with open(a.java, encoding="utf-8") as fh:
        java = json.load(fh)
    if a.from_json:
        with open(a.from_json, encoding="utf-8") as fh:
            rows = json.load(fh)["rows"]
        a.quick = "ours_median" not in rows[0]
    else:
        rows = measure(java, a.quick, a.jobs)
    summ = summary(rows, a.quick)
    table = markdown(rows, summ, a.quick)
    print(table)
    if a.json:
        with open(a.json, "w", encoding="utf-8") as fh:
            json.dump({"rows": rows, "summary": summ}, fh, indent=1)
    if a.write_docs:
        write_docs(table)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
