"""Policies: a model kind, layer sizes, a rule table and options; one self-describing file.

A policy file is a ``.npz`` archive holding ``rules`` (float64) and ``meta``
(UTF-8 JSON as uint8 bytes) with ``"format": "wnchl-policy"`` and a
``"version"``. Files are written atomically (temp file, then rename).
"""

from __future__ import annotations

import io
import json
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from wnchl.errors import ArgumentError, PolicyFileError, WnchlError
from wnchl.fileio import atomic_write
from wnchl.fixedpoint.models import FixedHL, FixedNcHL, FixedWNcHL
from wnchl.limits import check_mw, check_net_size, check_seed, real
from wnchl.models import HL, ControllerOptions, NcHL, WNcHL
from wnchl.models.bounds import check_rules
from wnchl.models.options import check_dtype, check_input_activation
from wnchl.nets import Net, check_model, check_sizes, genome_to_table, table_to_genome
from wnchl.policyfile import FORMAT, VERSION, as_path, policy_kwargs, read_policy_file
from wnchl.vocab import ACTIVATION_DTYPES, ARITHMETICS, FIXED_ACTIVATION_DTYPES, W0_INITS, choose

# Every controller a policy builds: float (wnchl.models) or fixed point (wnchl.fixedpoint).
AnyController = HL | NcHL | WNcHL | FixedHL | FixedNcHL | FixedWNcHL


@dataclass(frozen=True, eq=False)
class Policy:
    """Everything needed to rebuild a controller. Build with :func:`make_policy`."""

    model: str
    sizes: tuple[int, ...]
    rules: np.ndarray
    mw: int | None = None
    eta: float | None = None  # fixed η shared by every neuron/synapse; None = evolved
    input_activation: str = "tanh"
    w0: str = "zeros"
    seed: int = 0
    task: str | None = None
    meta: dict[str, Any] = field(default_factory=dict)  # free-form provenance (run, fitness…)

    @property
    def net(self) -> Net:
        return Net(self.sizes)

    def controller(
        self,
        dtype: object = np.float64,
        *,
        activation_dtype: str | None = None,
        arithmetic: str = "float",
    ) -> AnyController:
        """A fresh single controller: ``ctrl.reset(); action = ctrl.step(obs)``.

        ``activation_dtype`` = "int16" / "int8" rounds every stored activation to
        Q15 / Q7, as the microcontroller exports with those options do (default: "float",
        or "int8" with fixed arithmetic). ``arithmetic="fixed"``: the integer controller of
        :mod:`wnchl.fixedpoint` (float32 in and out), bit-identical to a fixed-point export.
        """
        options = self.controller_options(dtype, activation_dtype, arithmetic)
        return _build(self, self.rules, options, batched=False)

    def controller_options(
        self,
        dtype: object = np.float64,
        activation_dtype: str | None = None,
        arithmetic: str = "float",
    ) -> ControllerOptions:
        """The controller options of this policy at a given precision, storage, arithmetic."""
        return ControllerOptions(
            dtype=check_dtype(dtype),
            input_activation=self.input_activation,
            activation_dtype=default_activation_dtype(arithmetic, activation_dtype),
            arithmetic=arithmetic,
            w0=self.w0,
            seed=self.seed,
        )

    def genome(self) -> np.ndarray:
        """The effective parameters, in the genome order of :mod:`wnchl.nets`."""
        return table_to_genome(self.model, self.sizes, self.rules, self.eta is not None)

    def with_model(self, model: str, *, mw: int | None = None) -> Policy:
        """Convert between NcHL and WNcHL (same rules), e.g. the paper's RQ2.

        NcHL → WNcHL drops W⁰ (WNcHL's weights start at 0 by definition).
        """
        check_model(model)
        if (model == "hl") != (self.model == "hl"):
            raise WnchlError(f"cannot convert a {self.model} policy to {model}: rule tables differ")
        if mw is not None and model != "wnchl":
            raise ArgumentError(f"mw goes with model wnchl (a window length), not {model}")
        if model == "wnchl":
            return make_policy(
                model,
                self.sizes,
                self.rules,
                mw=mw if mw is not None else self.mw,
                eta=self.eta,
                input_activation=self.input_activation,
                w0="zeros",
                seed=self.seed,
                task=self.task,
                meta=dict(self.meta),
            )
        return make_policy(
            model,
            self.sizes,
            self.rules,
            eta=self.eta,
            input_activation=self.input_activation,
            w0=self.w0 if self.model != "wnchl" else "zeros",
            seed=self.seed,
            task=self.task,
            meta=dict(self.meta),
        )

    def describe(self) -> dict[str, Any]:
        return {
            "model": self.model,
            "sizes": list(self.sizes),
            "mw": self.mw,
            "eta": self.eta,
            "input_activation": self.input_activation,
            "w0": self.w0,
            "seed": self.seed,
            "task": self.task,
        }

    def save(self, path: str | os.PathLike) -> Path:
        """Write the policy file atomically and return its path."""
        path = as_path(path)
        if path.is_dir():
            raise ArgumentError(f"{path}: is a directory; give the policy file's name")
        check_rules(self.rules)  # a Policy built around make_policy must not reach a file
        meta = {"format": FORMAT, "version": VERSION, **self.describe(), "meta": _meta(self.meta)}
        text = json.dumps(meta, sort_keys=True)
        try:  # what load_policy will check, so that no file is written it then refuses
            make_policy(rules=self.rules, **policy_kwargs(json.loads(text), path))
        except (WnchlError, ValueError, TypeError, OverflowError) as exc:
            raise ArgumentError(f"{path}: not saved, the policy is inconsistent ({exc})") from None
        blob = np.frombuffer(text.encode(), dtype=np.uint8)
        buf = io.BytesIO()
        np.savez(buf, rules=np.asarray(self.rules, dtype=np.float64), meta=blob)
        return atomic_write(path, buf.getvalue())


def arithmetic_of(
    policy: Policy, arithmetic: str | None = None, activation_dtype: str | None = None
) -> tuple[str, str]:
    """(arithmetic, activation dtype) to run ``policy`` in: the ones given, else the ones
    it was trained with (``meta``, written by ``wnchl train``), else float."""
    meta = policy.meta if isinstance(policy.meta, dict) else {}
    stored = meta.get("arithmetic")
    stored = stored if isinstance(stored, str) and stored in ARITHMETICS else "float"
    if arithmetic is None:
        arithmetic = stored
    # Naming the arithmetic the policy was trained in keeps its activation storage too
    # (`--arithmetic float` on an int16-trained policy is that policy, not a float one).
    if (
        arithmetic == stored
        and activation_dtype is None
        and isinstance(meta.get("activation_dtype"), str)
    ):
        activation_dtype = meta["activation_dtype"]
    choose("arithmetic", arithmetic, ARITHMETICS)
    adt = default_activation_dtype(arithmetic, activation_dtype)
    choose("activation dtype", adt, ACTIVATION_DTYPES)
    return arithmetic, adt


@dataclass(frozen=True)
class Deployment:
    """A policy with the arithmetic its controller runs in (what ``wnchl eval`` scores).

    Anything that takes a policy for its ``controller()`` takes this too (picklable, so
    it goes to evaluation workers).
    """

    policy: Policy
    arithmetic: str = "float"
    activation_dtype: str | None = None

    def controller(self) -> AnyController:
        return self.policy.controller(
            arithmetic=self.arithmetic, activation_dtype=self.activation_dtype
        )

    @property
    def model(self) -> str:
        return self.policy.model

    @property
    def sizes(self) -> tuple[int, ...]:
        return self.policy.sizes

    @property
    def mw(self) -> int | None:
        return self.policy.mw

    @property
    def task(self) -> str | None:
        return self.policy.task

    @property
    def meta(self) -> dict[str, Any]:
        return self.policy.meta


def default_activation_dtype(arithmetic: str, activation_dtype: str | None) -> str:
    """The stored-activation format when none is named: "float", or "int8" for fixed."""
    if activation_dtype is not None:
        return activation_dtype
    return FIXED_ACTIVATION_DTYPES[0] if arithmetic == "fixed" else "float"


def _build(
    p: Policy, rules: np.ndarray, options: ControllerOptions, *, batched: bool
) -> AnyController:
    if options.arithmetic == "fixed":
        if p.model == "wnchl":
            return FixedWNcHL(p.sizes, rules, options, mw=int(p.mw or 0), batched=batched)
        fcls = FixedNcHL if p.model == "nchl" else FixedHL
        return fcls(p.sizes, rules, options, batched=batched)
    if p.model == "wnchl":
        mw = check_mw(p.mw, "WNcHL window M_w")  # a Policy built by hand may lack one
        return WNcHL(p.sizes, rules, options, mw=mw, batched=batched)
    cls = NcHL if p.model == "nchl" else HL
    return cls(p.sizes, rules, options, batched=batched)


def make_policy(
    model: str,
    sizes: object,
    rules: object,
    *,
    mw: int | None = None,
    eta: float | None = None,
    input_activation: str = "tanh",
    w0: str = "zeros",
    seed: int = 0,
    task: str | None = None,
    meta: dict[str, Any] | None = None,
) -> Policy:
    """Build a validated policy.

    Args:
        model: ``"hl"``, ``"nchl"`` or ``"wnchl"``.
        sizes: layer sizes ``(n_0, ..., n_L)``.
        rules: ``(N, 5)`` table ``[η, A, B, C, D]`` per neuron (NcHL / WNcHL) or
            ``(W, 5)`` per synapse (HL, synapse order of :mod:`wnchl.nets`).
        mw: window length M_w (WNcHL only, required there).
        eta: a fixed η for every rule (overwrites column 0), or None to use the table's.
        input_activation: φ applied to observations, ``"tanh"`` or ``"identity"``.
        w0: initial weights of HL / NcHL, ``"zeros"`` or ``"uniform"`` (U(-0.1, 0.1) from seed).
        seed: seed of the W⁰ draw.
        task: name of the task the policy was trained for (for the record and defaults).
    """
    model = check_model(model)
    sizes = check_sizes(sizes)
    check_net_size(sizes)
    net = Net(sizes)
    table = _real_array(rules, "rules")
    if table.shape != net.table_shape(model):
        raise WnchlError(
            f"{model} rules for sizes {sizes} must have shape {net.table_shape(model)}, "
            f"got {table.shape}"
        )
    if eta is not None:
        eta = real("eta", eta)
        table[:, 0] = eta
    check_rules(table)
    if model == "wnchl":
        if mw is None:
            raise WnchlError(f"a wnchl policy needs mw >= 1 (the window length), got {mw!r}")
        mw = check_mw(mw)
    elif mw is not None:
        raise WnchlError(f"mw only applies to wnchl, not {model}")
    if w0 not in W0_INITS:
        raise WnchlError(f"w0 must be one of {', '.join(W0_INITS)}, got {w0!r}")
    if model == "wnchl" and w0 != "zeros":
        raise WnchlError(
            f"w0 only applies to hl and nchl: a wnchl policy has no weights, got {w0!r}"
        )
    check_input_activation(input_activation)
    if task is not None and not isinstance(task, str):
        raise ArgumentError(f"task must be a task name (str) or None, got {task!r}")
    table.setflags(write=False)
    return Policy(
        model=model,
        sizes=sizes,
        rules=table,
        mw=mw,
        eta=eta,
        input_activation=input_activation,
        w0=w0,
        seed=check_seed(seed),
        task=task,
        meta=_meta(meta),
    )


def _real_array(value: object, name: str) -> np.ndarray:
    """``value`` as a fresh float64 array; strings, objects, complex numbers are refused."""
    try:
        arr = np.asarray(value)
    except ValueError:  # ragged nested lists
        raise ArgumentError(f"{name} must be a rectangular array of real numbers") from None
    if arr.dtype.kind not in "fiu":
        raise ArgumentError(f"{name} must be real numbers, got dtype {arr.dtype}")
    return np.array(arr, dtype=np.float64)


def _meta(meta: object) -> dict[str, Any]:
    """A copy of ``meta``, which must be a JSON-serialisable dict (it goes into the file)."""
    if meta is None:
        return {}
    if not isinstance(meta, dict):
        raise ArgumentError(f"meta must be a dict, got {type(meta).__name__}")
    try:
        json.dumps(meta, sort_keys=True)  # the file's own encoding (mixed keys fail here)
        _string_keys(meta)
    except (TypeError, ValueError, RecursionError) as exc:
        raise ArgumentError(f"meta must be JSON-serialisable: {exc}") from None
    return dict(meta)


def _string_keys(obj: object) -> None:
    """JSON turns a key 1 into "1": refuse it rather than hand back another dict."""
    if isinstance(obj, dict):
        for k, v in obj.items():
            if not isinstance(k, str):
                raise TypeError(f"key {k!r} is not a string")
            _string_keys(v)
    elif isinstance(obj, list | tuple):
        for v in obj:
            _string_keys(v)


def policy_from_genome(
    genome: np.ndarray,
    *,
    model: str,
    sizes: object,
    mw: int | None = None,
    eta: float | None = None,
    input_activation: str = "tanh",
    w0: str = "zeros",
    seed: int = 0,
    task: str | None = None,
) -> Policy:
    """Inverse of :meth:`Policy.genome`: ineffective table entries are 0."""
    g = _real_array(genome, "genome")
    if g.ndim != 1:
        raise ArgumentError(f"genome must be a 1-D array, got shape {g.shape}")
    if eta is not None:
        eta = real("eta", eta)
    table = genome_to_table(model, sizes, g, eta)
    return make_policy(
        model,
        sizes,
        table,
        mw=mw,
        eta=eta,
        input_activation=input_activation,
        w0=w0,
        seed=seed,
        task=task,
    )


def batch_controller(
    policies: list[Policy],
    dtype: object = np.float64,
    *,
    activation_dtype: str | None = None,
    arithmetic: str = "float",
) -> AnyController:
    """One population-batched controller for P policies of the same kind and shape.

    ``step`` takes a (P, n_0) batch and returns (P, n_L); row i is policy i's single
    controller to rounding (HL and fixed point: bit for bit; NcHL and WNcHL float sum in
    another order, within ~1e-14 in float64 and ~1e-6 in float32), and does not depend
    on P or on the other rows.
    """
    if isinstance(policies, Policy) or not isinstance(policies, list | tuple):
        raise ArgumentError(f"policies must be a list of Policy, got {type(policies).__name__}")
    if not policies:
        raise WnchlError("batch_controller needs at least one policy")
    bad = next((p for p in policies if not isinstance(p, Policy)), None)
    if bad is not None:
        raise ArgumentError(f"policies must be a list of Policy, got an item {bad!r}")
    first = policies[0]
    for p in policies[1:]:
        if (p.model, p.sizes, p.mw, p.input_activation, p.w0, p.seed) != (
            first.model,
            first.sizes,
            first.mw,
            first.input_activation,
            first.w0,
            first.seed,
        ):
            raise WnchlError("batched policies must share model, sizes, mw, input activation, w0")
    rules = np.stack([p.rules for p in policies])
    options = first.controller_options(dtype, activation_dtype, arithmetic)
    return _build(first, rules, options, batched=True)


def load_policy(path: str | os.PathLike) -> Policy:
    """Read a policy file (or ``zoo:NAME``, a shipped one); a missing, truncated, foreign,
    inconsistent or too-new file raises PolicyFileError (checks in :mod:`wnchl.policyfile`)."""
    if isinstance(path, str) and path.startswith("zoo:"):  # as everywhere a CLI takes one
        from wnchl.zoo import resolve

        path = resolve(path)
    path = as_path(path)
    meta, rules = read_policy_file(path)
    kwargs = policy_kwargs(meta, path)
    try:
        return make_policy(rules=rules, **kwargs)
    except (WnchlError, ValueError, TypeError, OverflowError) as exc:
        raise PolicyFileError(f"{path}: inconsistent policy file ({exc})") from None


__all__ = [
    "Deployment",
    "Policy",
    "batch_controller",
    "load_policy",
    "make_policy",
    "policy_from_genome",
]
