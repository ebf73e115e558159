"""Run every benchmark section and print one table of medians and ratios last.

Usage: ``python -m bench [SECTION ...]`` (sections: the ``bench_*.py`` files).
"""

from __future__ import annotations

import importlib
import pkgutil
import sys

import bench
from bench.common import Row


def main(argv: list[str]) -> int:
    mods = pkgutil.iter_modules(bench.__path__)
    found = sorted(m.name[6:] for m in mods if m.name.startswith("bench_"))
    wanted = argv or found
    unknown = [w for w in wanted if w not in found]
    if unknown:
        print(f"bench: unknown section(s) {unknown}; known: {found}", file=sys.stderr)
        return 2
    rows: list[Row] = []
    for name in wanted:
        print(f"== {name}", flush=True)
        mod = importlib.import_module(f"bench.bench_{name}")
        rows.extend(mod.run())
    width = max((len(r.metric) for r in rows), default=10)
    print()
    print(f"{'section':<10} {'metric':<{width}} {'value':>14} {'target':>14}  ok")
    for r in rows:
        ok = "" if r.ok is None else ("yes" if r.ok else "NO")
        val = f"{r.value:.4g} {r.unit}".strip()
        print(f"{r.section:<10} {r.metric:<{width}} {val:>14} {r.target:>14}  {ok}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
