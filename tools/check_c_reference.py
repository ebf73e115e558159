"""Record / compare the actions of generated C bitwise (guards changes to codegen/).

    python tools/check_c_reference.py record /tmp/c_ref.npz            # before a change
    python tools/check_c_reference.py compare /tmp/c_ref.npz           # after it
    python tools/check_c_reference.py record /tmp/c_ref.npz --targets  # + emulator replays

Every case exports one policy (HL / NcHL / WNcHL; float64 / float32; float, Q15 and Q7
stored activations; uniform and per-neuron η; tanh / identity inputs; W⁰; the naive
WNcHL variant; random nets of 1 to 5 weight layers), runs it on the host through cffi
over a seeded observation stream (with NaN / inf values), and records the actions,
the activations of every layer and the non-finite counts of every step. With
``--targets`` a few small exports are also replayed on the emulators (Cortex-M4,
Cortex-M0+, ATmega328P). ``compare`` exits 1 when any bit differs.
"""

from __future__ import annotations

import sys

import numpy as np

import wnchl
from wnchl.cbridge import load_library
from wnchl.export import to_cmodel

# (model, sizes, dtype, activation dtype, options)
CASES: list[tuple[str, tuple[int, ...], str, str, dict]] = []
for _model in ("hl", "nchl", "wnchl"):
    for _dtype in ("float64", "float32"):
        for _adt in ("float", "int16", "int8"):
            CASES.append((_model, (6, 9, 5, 3), _dtype, _adt, {}))
    CASES += [
        (_model, (5, 7, 4), "float64", "float", {"eta": 0.1}),
        (_model, (4, 6, 3), "float64", "float", {"input_activation": "identity"}),
        (_model, (3, 4, 5, 6, 4, 2), "float64", "float", {}),  # 5 weight layers
        (_model, (3, 4, 5, 6, 4, 2), "float32", "int8", {}),
        (_model, (7, 2), "float64", "float", {}),  # one weight layer
        (_model, (8, 16, 12, 6, 4), "float32", "float", {"eta": 0.05}),
    ]
    if _model != "wnchl":
        CASES.append((_model, (5, 6, 4, 3), "float64", "float", {"w0": "uniform", "seed": 7}))
        CASES.append((_model, (5, 6, 4, 3), "float32", "int16", {"w0": "uniform", "seed": 3}))
CASES.append(("wnchl", (5, 7, 4, 3), "float64", "float", {"variant": "naive", "mw": 4}))
CASES.append(("wnchl", (5, 7, 4, 3), "float32", "float", {"variant": "naive", "mw": 1}))
CASES.append(("wnchl", (6, 9, 5, 3), "float64", "float", {"mw": 7}))
# M_w >= 16: the host's blocked post loop (WNCHL_POST_BLOCK), 2 blocks + a tail
CASES.append(("wnchl", (6, 37, 16, 3), "float64", "float", {"mw": 20}))
CASES.append(("wnchl", (6, 37, 16, 3), "float32", "int8", {"mw": 17}))

TARGET_CASES = [
    ("cortex-m4", "wnchl", "float", {}),
    ("cortex-m4", "nchl", "int8", {}),
    ("cortex-m0plus", "hl", "float", {}),
    ("cortex-m0plus", "wnchl", "int16", {}),
    ("atmega328p", "wnchl", "int8", {}),
    ("atmega328p", "nchl", "float", {"w0": "uniform", "seed": 2}),
    ("atmega328p", "hl", "int16", {}),
]


def _policy(model: str, sizes: tuple[int, ...], seed: int, opts: dict):
    rng = np.random.default_rng(seed)
    net = wnchl.nets.Net(sizes)
    rows = net.n_synapses if model == "hl" else net.n_neurons
    kw = {k: v for k, v in opts.items() if k not in ("variant", "mw")}
    mw = opts.get("mw", int(rng.integers(1, 5))) if model == "wnchl" else None
    return wnchl.make_policy(model, sizes, rng.uniform(-1, 1, (rows, 5)), mw=mw, **kw)


def _observations(n_in: int, t: int, seed: int, finite: bool = False) -> np.ndarray:
    obs = np.random.default_rng(1000 + seed).normal(scale=2.0, size=(t, n_in))
    if finite:
        return obs
    obs[3, 0] = np.nan
    obs[7, n_in - 1] = np.inf
    obs[11, n_in // 2] = -np.inf
    return obs


def record_host() -> dict[str, np.ndarray]:
    out: dict[str, np.ndarray] = {}
    for k, (model, sizes, dtype, adt, opts) in enumerate(CASES):
        p = _policy(model, sizes, k, opts)
        cm = to_cmodel(
            p,
            name=f"ref{k}",
            dtype=dtype,
            activation_dtype=adt,
            variant=opts.get("variant", "lowrank"),
        )
        c = load_library(cm).controller()
        acts, layers, bad = [], [], []
        for o in _observations(sizes[0], 30, k):
            acts.append(c.step(o))
            layers.append(np.concatenate(c.activations))
            bad.append(c.last_nonfinite)
        out[f"h{k}_act"] = np.array(acts)
        out[f"h{k}_layers"] = np.array(layers)
        out[f"h{k}_bad"] = np.array(bad)
    return out


def record_targets() -> dict[str, np.ndarray]:
    from wnchl.targets import run_on_target

    out: dict[str, np.ndarray] = {}
    for k, (target, model, adt, opts) in enumerate(TARGET_CASES):
        p = _policy(model, (6, 9, 5, 3), 100 + k, opts)
        cm = to_cmodel(p, name=f"tref{k}", dtype="float32", activation_dtype=adt)
        run = run_on_target(cm, target, _observations(6, 12, 100 + k, finite=True))
        out[f"t{k}_act"] = run.actions
        out[f"t{k}_bad"] = np.array([run.nonfinite_steps])
    return out


def main(argv: list[str]) -> int:
    args = [a for a in argv[1:] if not a.startswith("--")]
    if len(args) != 2 or args[0] not in ("record", "compare"):
        print(__doc__)
        return 2
    mode, path = args
    targets = "--targets" in argv
    if mode == "compare":
        ref = np.load(path)
        targets = targets or any(k.startswith("t") for k in ref.files)
    got = record_host()
    if targets:
        got.update(record_targets())
    if mode == "record":
        np.savez(path, **got)
        print(f"recorded {len(CASES)} host cases{' + targets' if targets else ''} to {path}")
        return 0
    bad = 0
    for key in ref.files:
        a, b = ref[key], got.get(key)
        if b is None or a.shape != b.shape or a.tobytes() != b.tobytes():
            bad += 1
            print(f"DIFFERS {key}")
    print(f"{len(ref.files)} arrays bitwise identical" if not bad else f"{bad} arrays differ")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
