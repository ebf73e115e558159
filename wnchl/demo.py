"""``make demo``: train a WNcHL policy from scratch in a few minutes, then score it.

Default preset: ``ant-medium`` (28-128-64-8). Why the Ant rather than the VSR worm:
a poor Ant policy is stopped early (no progress after step 200), so the first
generations cost ~0.2 s per evaluation, while every VSR episode runs its full 60 s
of simulated time (~1 s of CPU); within a few minutes on 2 cores the Ant gets ~10x
more evaluations and its fitness (distance walked / dt) visibly rises. Episodes are
capped at 400 steps to bound the run time as the walkers improve.

Usage: ``python -m wnchl.demo [--task ant-medium] [--gens 30] [--workers 2] [--out demo-out]``
"""

from __future__ import annotations

import argparse
import shutil
import sys
import time
from pathlib import Path

import numpy as np

from wnchl.errors import WnchlError


def export_and_verify(
    policy_path: Path, task_name: str, out_dir: Path, *, paper_table: bool = True
) -> bool:
    """The demo's last stage: export → compile → verify, with the memory report beside
    the paper's Ant-high figures. Returns True when verification passed."""
    import wnchl
    from wnchl.checks.verify import verify
    from wnchl.export import export_policy, memory_report, to_cmodel

    policy = wnchl.load_policy(policy_path)
    out = Path(out_dir) / "c"
    res = export_policy(policy, out, name="policy", dtype="float32")
    print(f"exported {policy.model} policy to {out}/policy.h, policy.c (float32)")
    print(res.memory.to_text())
    steps = min(wnchl.make_task(task_name).max_steps, 400)
    rep = verify(policy, task_name, episodes=1, dtype="float64", max_steps=steps, name="policy64")
    print(rep.to_text())
    rep32 = verify(policy, task_name, episodes=1, dtype="float32", max_steps=steps)
    print("\n".join(rep32.to_text().splitlines()[:3]))
    print("PASS" if rep32.passed else "FAIL: " + "; ".join(rep32.failures))
    if not paper_table:
        return rep.passed and rep32.passed
    # The paper's headline: Ant high (28-256-128-8), NcHL ≈ 170 kB vs WNcHL M_w = 2 ≈ 11 kB.
    sizes = (28, 256, 128, 8)
    rules = np.random.default_rng(0).uniform(-1, 1, (sum(sizes), 5))  # η evolved, as on the Ant
    print("Ant high (28-256-128-8), float32, this toolkit vs the paper:")
    for model, mw, paper in (("nchl", None, "≈ 170 kB"), ("wnchl", 2, "≈ 11 kB")):
        p = wnchl.make_policy(model, sizes, rules, mw=mw)
        m = memory_report(to_cmodel(p, name=f"anthigh_{model}", dtype="float32"))
        print(
            f"  {model:6}{f' M_w={mw}' if mw else '      '}: rules {m.rule_bytes} B + state "
            f"{m.state_bytes} B = {(m.rule_bytes + (m.state_bytes or 0)) / 1000:.1f} kB "
            f"(paper's count {m.paper_bytes / 1000:.1f} kB; paper: {paper})"
        )
    return rep.passed and rep32.passed


def main(argv: list[str] | None = None) -> int:
    import wnchl
    from wnchl.es import random_policies
    from wnchl.evaluate import eval_seeds, evaluate_policy
    from wnchl.train import make_config, train

    ap = argparse.ArgumentParser(
        prog="python -m wnchl.demo",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    ap.add_argument("--task", default="ant-medium")
    ap.add_argument("--gens", type=int, default=30)
    ap.add_argument("--pop", type=int, default=20)
    ap.add_argument("--mw", type=int, default=2)
    ap.add_argument("--max-steps", type=int, default=400)
    # Two episodes per evaluation: with one, ES1's elite keeps a lucky score and the saved
    # policy re-scores far below it (measured: 81.6 in training, 2.4 on fresh episodes);
    # with two it re-scores 23 (random policies: -3.9) at twice the cost.
    ap.add_argument("--episodes", type=int, default=2)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", default="demo-out")
    args = ap.parse_args(argv)

    out = Path(args.out)
    run_dir = out / "run"
    if (run_dir / "log.jsonl").exists():  # a previous demo: start from scratch
        shutil.rmtree(run_dir)
    cfg = make_config(
        dict(
            task=args.task,
            model="wnchl",
            mw=args.mw,
            es="es1",
            pop=args.pop,
            gens=args.gens,
            seed=args.seed,
            max_steps=args.max_steps,
            episodes=args.episodes,
            workers=args.workers,
            out=str(run_dir),
        )
    )
    print(
        f"Training a WNcHL (M_w = {args.mw}) policy on {args.task} with ES1: pop {args.pop}, "
        f"{args.gens} generations, {args.workers} workers, episodes <= {args.max_steps} steps"
    )
    print(f"{'gen':>4} {'best':>9} {'mean':>9} {'best so far':>12} {'time':>7}")
    t0 = time.perf_counter()

    def show(rec: dict) -> None:
        print(
            f"{rec['gen']:4d} {rec['best']:9.2f} {rec['mean']:9.2f} {rec['best_so_far']:12.2f} "
            f"{time.perf_counter() - t0:6.0f}s",
            flush=True,
        )

    try:
        res = train(cfg, progress="off", callback=show)
    except WnchlError as exc:
        print(f"demo: error: {exc}", file=sys.stderr)
        return 2
    if res.interrupted:
        print(f"interrupted; resume with: wnchl train --resume {run_dir}", file=sys.stderr)
        return 130
    policy_path = out / "wnchl-demo.policy"
    shutil.copyfile(run_dir / "best.policy", policy_path)

    # Re-score the best policy on fresh episodes, beside a random WNcHL policy.
    task = wnchl.make_task(args.task)
    seeds = eval_seeds(args.seed + 1, 6)
    best = wnchl.load_policy(policy_path)
    rand = random_policies(
        "wnchl", task.sizes, 1, seed=args.seed, mw=args.mw, eta=task.fixed_eta, task=args.task
    )[0]
    kw = dict(workers=args.workers, max_steps=args.max_steps)
    f_best = evaluate_policy(best, task, seeds, **kw)
    f_rand = evaluate_policy(rand, task, seeds, **kw)
    print(
        f"\nbest policy on {len(seeds)} fresh episodes: {np.mean(f_best):.2f} "
        f"(a random WNcHL policy: {np.mean(f_rand):.2f})"
    )
    print(f"saved {policy_path} (run directory: {run_dir}); total {time.perf_counter() - t0:.0f} s")

    if not export_and_verify(policy_path, args.task, out):
        print("demo: verification FAILED (see above)", file=sys.stderr)
        return 1
    if not zoo_stage(args.task, out, workers=args.workers, seed=args.seed):
        print("demo: verification of the zoo policy FAILED (see above)", file=sys.stderr)
        return 1
    return 0


def zoo_choice(entries: list[dict], task_name: str) -> str | None:
    """The zoo entry the demo verifies: the task's best-scoring shipped policy, weightless
    if the zoo has one (the controller the demo is about); None without one."""
    ours = [e for e in entries if e["task"] == task_name]
    ours = [e for e in ours if e["model"] == "wnchl"] or ours
    return max(ours, key=lambda e: e["test_mean"])["name"] if ours else None


def zoo_stage(task_name: str, out: Path, *, workers: int, seed: int) -> bool:
    """Score a shipped, really trained policy of the same task, then export and verify
    it like the demo's own one. Returns True when it passed (or there is none)."""
    import wnchl
    from wnchl import zoo
    from wnchl.evaluate import eval_seeds, evaluate_policy

    name = zoo_choice(zoo.entries(), task_name)
    if name is None:
        print(f"\n(no zoo policy for {task_name}: `wnchl zoo` lists the shipped ones)")
        return True
    e = zoo.entry(name)
    mw = f" M_w = {e['mw']}" if e["mw"] else ""
    # A warm-started entry's evaluations include the search that found its start.
    start = f" (warm start from {e['start']})" if e.get("start") else ""
    print(
        f"\nA policy from the zoo, zoo:{name}: {e['model']}{mw}, found by {e['strategy']} "
        f"in {e['evaluations']} evaluations{start}; held-out test {e['test_mean']:.0f} "
        f"± {e['test_std']:.0f} over {e.get('test_episodes', '?')} episodes of 1000 steps"
    )
    policy = wnchl.load_policy(zoo.path_of(name))
    seeds = eval_seeds(seed + 2, 4)
    scores = evaluate_policy(policy, wnchl.make_task(task_name), seeds, workers=workers)
    print(f"  on {len(seeds)} fresh 1000-step episodes here: {np.mean(scores):.0f}")
    return export_and_verify(zoo.path_of(name), task_name, out / "zoo", paper_table=False)


if __name__ == "__main__":
    sys.exit(main())
