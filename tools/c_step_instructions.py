"""Instructions per control step of the generated C on the host, from valgrind.

Exports an ant-high (28-256-128-8) policy with random rules (seed 0, η = 0.1) as
NcHL and as WNcHL at each M_w given, builds it with ``gcc -std=c99 -O2`` beside a
small driver, and runs it under ``valgrind --tool=callgrind`` for two step counts:
the difference over the extra steps is the cost of a step, without start-up. Counts
are deterministic, unlike timings on a shared machine (docs/export.md quotes them).
Extra ``-D`` flags select the kernel's loop layouts (e.g. ``-DWNCHL_PRE_BY_SLOT=0``)::

    python tools/c_step_instructions.py [--mw 2 16 128] [--dtype float32] [-D...]
"""

from __future__ import annotations

import argparse
import os
import re
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)
SIZES = (28, 256, 128, 8)
STEPS = (50, 150)

DRIVER = r"""
#include <stdio.h>
#include <stdlib.h>
#include "ctrl.h"
int main(int argc, char **argv) {
    static ctrl_state_t s;
    ctrl_real_t obs[CTRL_N_IN], act[CTRL_N_OUT];
    double acc = 0.0;
    int n = atoi(argv[1]), t, i;
    ctrl_init(&s);
    for (t = 0; t < n; ++t) {
        for (i = 0; i < (int)CTRL_N_IN; ++i) {
            obs[i] = (ctrl_real_t)((t * 7 + i * 13) % 17) / (ctrl_real_t)8 - (ctrl_real_t)1;
        }
        ctrl_step(&s, obs, act);
        acc += (double)act[0];
    }
    printf("%g\n", acc);
    return 0;
}
"""


def per_step(policy, dtype: str, flags: list[str], work: Path) -> float:
    from wnchl.export import export_policy

    out = work / "c"
    export_policy(policy, out, name="ctrl", dtype=dtype, measure=False)
    (out / "main.c").write_text(DRIVER)
    exe = out / "step.bin"
    cmd = ["gcc", "-std=c99", "-O2", *flags, "-I", str(out), str(out / "main.c")]
    subprocess.run([*cmd, str(out / "ctrl.c"), "-lm", "-o", str(exe)], check=True)
    counts = []
    for n in STEPS:
        r = subprocess.run(
            ["valgrind", "--tool=callgrind", f"--callgrind-out-file={work / 'cg.out'}", str(exe)]
            + [str(n)],
            capture_output=True,
            text=True,
            check=True,
        )
        m = re.search(r"Collected : (\d+)", r.stderr)
        if m is None:
            raise SystemExit(f"no instruction count from valgrind:\n{r.stderr[-500:]}")
        counts.append(int(m.group(1)))
    return (counts[1] - counts[0]) / (STEPS[1] - STEPS[0])


def main() -> None:
    import wnchl

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--mw", type=int, nargs="+", default=[2])
    ap.add_argument("--dtype", choices=("float32", "float64"), default="float32")
    args, flags = ap.parse_known_args()
    bad = [f for f in flags if not f.startswith("-D")]
    if bad:
        ap.error(f"only -D flags pass through to gcc, got {' '.join(bad)}")
    rules = np.random.default_rng(0).normal(0.0, 0.3, (sum(SIZES), 5))
    rows = [("nchl", None)] + [("wnchl", mw) for mw in args.mw]
    print(f"C {args.dtype} step, ant-high, gcc -O2 {' '.join(flags)}".rstrip())
    for model, mw in rows:
        pol = wnchl.make_policy(model, SIZES, rules, eta=0.1, mw=mw)
        with tempfile.TemporaryDirectory() as tmp:
            n = per_step(pol, args.dtype, flags, Path(tmp))
        label = "NcHL" if mw is None else f"WNcHL M_w={mw}"
        print(f"  {label:14s} {n:12,.0f} instructions per step")


if __name__ == "__main__":
    main()
