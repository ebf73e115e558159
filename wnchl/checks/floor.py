"""Rounding floors: how far two correct floating-point implementations drift apart.

A float export of a trained policy differs from the Python model by summation order
only, and how much that matters depends on the policy (trained NcHL weights reach 1e3,
so one reordered dot product moves an action by 1e-8, far above a fixed 1e-9). The
lockstep check therefore measures the floor on the policy itself: the same Python model
with its *hidden neurons permuted*, which computes the same function with every sum over
a hidden layer in another order (:func:`reordered`). The export passes when it stays
within a factor of that floor (``LOCKSTEP_FLOOR_FACTOR`` in :mod:`wnchl.checks.compare`).

The floor is the largest drift of several such reorderings (:data:`FLOOR_SAMPLES`
permutations and the batched code path), not of one. A trained plastic controller can
be chaotic on its own: over a 3600-step VSR episode its weights amplify a rounding
difference until the actions differ by 0.01-0.3. How far one reordering drifts is then
a draw from a wide distribution (five permutations of `zoo:vsr-worm-high-nchl` drifted
8.8e-3 to 2.3e-1, its float64 C 2.8e-1, the C's first 1e-12 difference coming later
than any permutation's), and a floor of one draw failed correct exports.

Policies whose W⁰ is drawn from a seed (``w0="uniform"``) cannot be permuted without
changing that draw; their floor comes from the population-batched code path instead
(other numpy calls, other orders), which for HL is the same code (floor 0: the fixed
bound then applies alone).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from wnchl.nets import Net

if TYPE_CHECKING:
    from wnchl.policy import Policy
    from wnchl.tasks.runner import Controller


def _permutation(net: Net, seed: int) -> np.ndarray:
    """A neuron permutation that moves hidden neurons inside their layer only."""
    rng = np.random.default_rng(seed)
    perm = np.arange(net.n_neurons)
    for l in range(1, net.n_layers):  # hidden layers
        sl = net.layer_slice(l)
        perm[sl] = sl.start + rng.permutation(sl.stop - sl.start)
    return perm


def reordered(policy: Policy, seed: int = 12345) -> Policy | None:
    """The same policy with hidden neurons permuted (None if W⁰ is a seeded draw)."""
    import wnchl

    net = Net(policy.sizes)
    if policy.model != "wnchl" and policy.w0 != "zeros":
        return None
    if net.n_layers < 2:
        return None
    perm = _permutation(net, seed)
    rules = np.asarray(policy.rules)
    if policy.model == "hl":
        # synapse (l, i, j) of the permuted net is (l, π(i), π(j)) of the original
        off = net.neuron_offsets
        parts = []
        for l, (a, b) in enumerate(zip(net.sizes[:-1], net.sizes[1:], strict=True)):
            r = rules[net.synapse_offsets[l] : net.synapse_offsets[l + 1]].reshape(a, b, 5)
            pi = perm[off[l] : off[l + 1]] - off[l]
            pj = perm[off[l + 1] : off[l + 2]] - off[l + 1]
            parts.append(r[pi][:, pj].reshape(a * b, 5))
        new = np.concatenate(parts)
    else:
        new = rules[perm]
    return wnchl.make_policy(
        policy.model,
        policy.sizes,
        new,
        mw=policy.mw,
        eta=policy.eta,
        input_activation=policy.input_activation,
        w0=policy.w0,
        seed=policy.seed,
        task=policy.task,
    )


class _BatchOfOne:
    """A population-batched controller of one member behind the single interface."""

    def __init__(self, ctrl: Controller) -> None:
        self.ctrl = ctrl
        self.n_in, self.n_out = ctrl.n_in, ctrl.n_out

    def reset(self) -> None:
        self.ctrl.reset()

    def step(self, obs: np.ndarray) -> np.ndarray:
        return np.asarray(self.ctrl.step(np.asarray(obs)[None]))[0]


# Permutation seeds of the floor's reorderings (the batched path is one more sample).
FLOOR_SAMPLES = (12345, 1, 2)


def floor_controllers(policy: Policy, dtype: object) -> list[Controller]:
    """Python controllers of ``policy`` whose sums run in other orders: the hidden
    neurons permuted (:data:`FLOOR_SAMPLES`, when W⁰ allows it) and the batched path."""
    import wnchl

    out: list[Controller] = []
    for seed in FLOOR_SAMPLES:
        other = reordered(policy, seed=seed)
        if other is None:
            break
        out.append(other.controller(dtype))
    out.append(_BatchOfOne(wnchl.batch_controller([policy], dtype)))
    return out
