"""Where an Ant training step goes, in instructions (valgrind), not seconds.

Timings on a shared, loaded machine swing by 2-5x; instruction counts do not. This
replays one recorded closed-loop episode (ant-medium, a random NcHL genome) in several
ways, each in its own ``valgrind --tool=callgrind`` run, and prints instructions per
step: bare physics (``setJointMotorControlArray`` + ``stepSimulation``), ``env.step``,
the controller alone, the whole training episode (``run_episode``), and pybullet's
own query calls inside ``env.step``. Instructions are not time (the controller's BLAS
code retires more per cycle than the physics), so ``make bench`` keeps the time ratios;
this tells which part is worth cutting. ``env.step`` makes its pybullet calls in C
(``wnchl/tasks/ant_kernel.c``) where it can; ``WNCHL_ANT_KERNEL=0`` counts the Python
calls instead, as before the kernel. Needs valgrind (``apt-get install valgrind``)::

    python tools/ant_step_cost.py [--steps 300] [--model nchl|wnchl] [--task ant-medium]
"""

from __future__ import annotations

import argparse
import os
import re
import subprocess
import sys
import tempfile

import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)
MODES = ("none", "raw", "env", "ctrl", "episode")
QUERIES = (
    "getJointStates",
    "getLinkStates",
    "getBasePositionAndOrientation",
    "getBaseVelocity",
    "getContactPointData",
    "getEulerFromQuaternion",
    "setJointMotorControlArray",
    "stepSimulation",
)


def _policy(task, model: str):
    import wnchl

    dim = wnchl.genome_size(model, task.sizes, False)
    genome = np.random.default_rng(5).uniform(-1, 1, dim)
    mw = 2 if model == "wnchl" else None
    return wnchl.policy_from_genome(genome, model=model, sizes=task.sizes, mw=mw)


def _record(task_name: str, model: str, steps: int, out: str) -> int:
    """One episode's observations and actions (stops at the first termination)."""
    import wnchl

    task = wnchl.make_task(task_name)
    env, ctrl = task.make_env(0), _policy(task, model).controller()
    ctrl.reset()
    obs, _ = env.reset(seed=1)
    o, a = [], []
    for _ in range(steps):
        o.append(obs)
        a.append(ctrl.step(obs))
        obs, _, term, trunc, _ = env.step(a[-1])
        if term or trunc:
            break
    np.savez(out, obs=np.array(o), actions=np.array(a))
    return len(a)


def _child(mode: str, task_name: str, model: str, path: str) -> None:
    """The measured process: set up, then run ``mode`` over the recorded episode once."""
    import wnchl
    from wnchl.tasks.ant import _REV, POWER, _load_pybullet
    from wnchl.tasks.runner import run_episode

    data = np.load(path)
    task = wnchl.make_task(task_name)
    pb = _load_pybullet()
    env, ctrl = task.make_env(0), _policy(task, model).controller()
    actions = list(data["actions"])
    forces = (POWER * np.clip(data["actions"], -1, 1)).tolist()
    env.reset(seed=1)
    if mode == "raw":
        for f in forces:
            pb.setJointMotorControlArray(
                env.robot, _REV, pb.TORQUE_CONTROL, forces=f, physicsClientId=env.client
            )
            pb.stepSimulation(physicsClientId=env.client)
    elif mode == "env":
        for a in actions:
            env.step(a)
    elif mode == "ctrl":
        ctrl.reset()
        for o in data["obs"]:
            ctrl.step(o)
    elif mode == "episode":
        run_episode(ctrl, env, task.make_fitness(), seed=1, max_steps=len(actions))


def _callgrind(mode: str, args: argparse.Namespace, path: str, tmp: str) -> tuple[int, dict]:
    out = os.path.join(tmp, f"cg.{mode}")
    cmd = [
        "valgrind",
        "--tool=callgrind",
        f"--callgrind-out-file={out}",
        sys.executable,
        os.path.abspath(__file__),
        "--child",
        mode,
        "--task",
        args.task,
        "--model",
        args.model,
        "--data",
        path,
    ]
    subprocess.run(cmd, check=True, capture_output=True)
    with open(out) as fh:
        total = int(re.search(r"^summary: (\d+)", fh.read(), re.M).group(1))
    calls = {}
    if mode == "env":
        ann = subprocess.run(
            ["callgrind_annotate", "--inclusive=yes", "--threshold=100", out],
            check=True,
            capture_output=True,
            text=True,
        ).stdout
        for name in QUERIES:
            m = re.search(r"^\s*([\d,]+) .*pybullet\.c:pybullet_" + name + r" ", ann, re.M)
            calls[name] = int(m.group(1).replace(",", "")) if m else 0
    return total, calls


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=300)
    ap.add_argument("--task", default="ant-medium")
    ap.add_argument("--model", default="nchl", choices=("nchl", "wnchl"))
    ap.add_argument("--child", choices=MODES)
    ap.add_argument("--data")
    args = ap.parse_args()
    if args.child:
        _child(args.child, args.task, args.model, args.data)
        return 0
    with tempfile.TemporaryDirectory() as tmp:
        path = os.path.join(tmp, "episode.npz")
        n = _record(args.task, args.model, args.steps, path)
        res = {m: _callgrind(m, args, path, tmp) for m in MODES}
    base = res["none"][0]
    per = {m: (res[m][0] - base) / n for m in MODES if m != "none"}
    raw = per["raw"]
    print(f"{args.task} {args.model}: {n} steps, instructions per step (setup subtracted)")
    print(f"  bare physics (set torques + stepSimulation)  {raw:10.0f}")
    for m, label in (
        ("env", "env.step over bare physics"),
        ("ctrl", "controller step"),
        ("episode", "training episode over bare physics"),
    ):
        v = per[m] - raw if m != "ctrl" else per[m]
        print(f"  {label:<44} {v:10.0f}  ({v / raw:6.1%} of physics)")
    calls = res["env"][1]
    in_raw = ("stepSimulation", "setJointMotorControlArray")
    queries = sum(v for k, v in calls.items() if k not in in_raw) / n
    print(
        f"  pybullet calls inside env.step besides physics {queries:8.0f}  ({queries / raw:6.1%})"
    )
    for k, v in calls.items():
        print(f"    {k:<42} {v / n:10.0f}")
    print(f"  bare physics / training episode: {raw / per['episode']:.3f} (instruction ratio)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
