"""Shared machinery of the plastic controllers.

Every controller is written once, population-batched: arrays carry a leading
axis of P controllers. A single controller is the P = 1 case with the batch axis
hidden (``step(obs)`` takes ``(n_0,)`` and returns ``(n_L,)``).
"""

from __future__ import annotations

import numpy as np

from wnchl.errors import WnchlError
from wnchl.models.bounds import OBS_BOUND, check_rules
from wnchl.models.options import DEFAULT_OPTIONS, ControllerOptions
from wnchl.nets import Net

# Stored-activation formats for small chips: values kept as Q7 / Q15 fixed point.
# Scale S: q = clip(floor(x·S + 0.5), -S, S - 1), value = q / S. Both steps are exact in
# binary floating point, so the C runtime reproduces them bit for bit.
ACTIVATION_SCALES = {"float": None, "int16": 2.0**15, "int8": 2.0**7}


def quantize(x: np.ndarray, activation_dtype: str) -> np.ndarray:
    """Round activations to the stored format (a no-op for "float"), in x's dtype."""
    scale = ACTIVATION_SCALES[activation_dtype]
    if scale is None:
        return x
    q = np.floor(x * x.dtype.type(scale) + x.dtype.type(0.5))
    np.clip(q, -scale, scale - 1, out=q)
    q *= x.dtype.type(1.0 / scale)
    return q


def role_coefficients(rules: np.ndarray, net: Net, l: int) -> tuple[np.ndarray, ...]:
    """Constant factors of ``2ΔW = U Vᵀ`` for weight layer l (1-based), batched.

    ``rules`` is (P, N, 5). With p = pre activations and q = post activations,
    ``U = p ⊗ Kp + K0`` and ``V = q ⊗ Lq + L0`` (docs/models.md), with the 8 columns
    ordered so that the activation-dependent ones sit together:
    ``U = [ηA∘p, A∘p, ηC∘p, C∘p, η, 1, ηD, D]`` and
    ``V = [1, η, C∘q, ηC∘q, B∘q, ηB∘q, D, ηD]``
    (η, A, C, D of the pre neurons in U; η, B, C, D of the post neurons in V).
    So U's columns 0-3 and V's columns 2-5 change with the activations; the rest
    are constants. Returns ``(Kp, K0, Lq, L0)``, shapes (P, n_in, 8) x 2, (P, n_out, 8) x 2.
    """
    pre = rules[:, net.layer_slice(l - 1)]
    post = rules[:, net.layer_slice(l)]
    e, a, c, d = pre[..., 0], pre[..., 1], pre[..., 3], pre[..., 4]
    z = np.zeros_like(e)
    kp = np.stack([e * a, a, e * c, c, z, z, z, z], axis=-1)
    k0 = np.stack([z, z, z, z, e, np.ones_like(e), e * d, d], axis=-1)
    e, b, c, d = post[..., 0], post[..., 2], post[..., 3], post[..., 4]
    z = np.zeros_like(e)
    lq = np.stack([z, z, c, e * c, b, e * b, z, z], axis=-1)
    l0 = np.stack([np.ones_like(e), e, z, z, z, z, d, e * d], axis=-1)
    return kp, k0, lq, l0


U_VARYING = slice(0, 4)  # columns of U that scale with the pre activations
V_VARYING = slice(2, 6)  # columns of V that scale with the post activations


def rule_table(net: Net, model: str, rules: object, batched: bool) -> np.ndarray:
    """``rules`` as a checked (P, *table) float64 array (P = 1 unless ``batched``), for
    every controller, float or fixed point."""
    r = np.asarray(rules, dtype=np.float64)
    if r.ndim == 2:
        r = r[None]
    expected = net.table_shape(model)
    if r.ndim != 3 or r.shape[1:] != expected:
        raise WnchlError(
            f"{model} rules for sizes {net.sizes} must have shape "
            f"{expected} (or (P, *{expected}) batched), got {r.shape}"
        )
    check_rules(r if batched else r[0])
    if not batched and r.shape[0] != 1:
        raise WnchlError("a single controller takes one rule table; use batch_controller")
    return r


class PlasticBase:
    """Common state and interface: reset(), step(obs), activations, preactivations.

    Bad observations (wnchl.models.bounds): a non-finite value is used as 0, and
    ``last_nonfinite`` / ``nonfinite_total`` count them (for the last step / since
    ``reset``; per controller for a batch), as the C step's return value does; identity
    inputs are clamped to ±OBS_BOUND.
    """

    model = ""

    def __init__(
        self,
        sizes: tuple[int, ...],
        rules: np.ndarray,
        options: ControllerOptions = DEFAULT_OPTIONS,
        *,
        batched: bool = False,
    ) -> None:
        if not isinstance(options, ControllerOptions):
            raise WnchlError(f"options must be a ControllerOptions, got {type(options).__name__}")
        self.net = Net(tuple(sizes))
        self.options = options
        self.activation_dtype = options.activation_dtype
        self.dtype = options.dtype
        self.input_activation = options.input_activation
        rules = rule_table(self.net, self.model, rules, batched)
        self.batched = batched
        self.population = rules.shape[0]
        self.rules = rules.astype(self.dtype)
        self.n_in = self.net.sizes[0]
        self.n_out = self.net.sizes[-1]
        self._obs_shape = (self.population, self.n_in) if batched else (self.n_in,)
        if batched:
            self._no_bad: int | np.ndarray = np.zeros(self.population, dtype=np.int64)
            self._no_bad.setflags(write=False)
        else:
            self._no_bad = 0
        self._acts: list[np.ndarray] = []
        self._pre: list[np.ndarray | None] = []

    # --- public interface --------------------------------------------------------
    def reset(self) -> None:
        """Start an episode: initial plastic state, bad-observation counts at 0."""
        self.last_nonfinite = self._no_bad
        self.nonfinite_total = self._no_bad
        self._reset()

    def step(self, obs: np.ndarray) -> np.ndarray:
        if getattr(obs, "dtype", None) is not None and obs.dtype.kind == "c":  # the cast
            # would drop the imaginary part with a warning (a complex list fails the cast)
            raise WnchlError(f"observation must be {self._obs_shape} real numbers, got complex")
        try:
            if self.dtype == np.float32 and getattr(obs, "dtype", None) != np.float32:
                with np.errstate(over="ignore"):  # beyond float32: inf, then counted as bad
                    x = np.asarray(obs, dtype=self.dtype)
            else:
                x = np.asarray(obs, dtype=self.dtype)
        except (TypeError, ValueError) as e:  # strings, objects, ragged lists
            raise WnchlError(f"observation must be {self._obs_shape} real numbers: {e}") from None
        if x.shape != self._obs_shape:
            raise WnchlError(f"observation must have shape {self._obs_shape}, got {x.shape}")
        if np.isfinite(x).all():
            self.last_nonfinite = self._no_bad
        else:
            x = self._zero_nonfinite(x)
        if self.input_activation == "tanh":
            a0 = np.tanh(x)
        else:
            a0 = np.clip(x, -OBS_BOUND, OBS_BOUND).astype(self.dtype, copy=False)
        if self.activation_dtype != "float":
            a0 = quantize(a0, self.activation_dtype)
        if self._flat:  # a copy: a caller clipping the action in place must not edit
            return self._step1(a0).copy()  # the recorded activations
        out = self._step(a0.reshape(self.population, self.n_in))
        return out if self.batched else out[0]

    def _zero_nonfinite(self, x: np.ndarray) -> np.ndarray:
        """x with its non-finite values replaced by 0, counted per controller."""
        finite = np.isfinite(x)
        bad = np.count_nonzero(~finite, axis=-1)
        if not self.batched:
            bad = int(bad)
        self.last_nonfinite = bad
        self.nonfinite_total = self.nonfinite_total + bad
        return np.where(finite, x, self.dtype.type(0))

    @property
    def activations(self) -> list[np.ndarray]:
        """Post-activations of every layer at the last step (layer 0 = φ(obs))."""
        if self.batched or self._flat:
            return self._acts
        return [a[0] for a in self._acts]

    @property
    def preactivations(self) -> list[np.ndarray | None]:
        """Pre-activations of every non-input layer at the last step (None for layer 0)."""
        if self.batched or self._flat:
            return self._pre
        return [None if p is None else p[0] for p in self._pre]

    # --- for subclasses ----------------------------------------------------------
    @property
    def _flat(self) -> bool:
        """Single controller with a P = 1 fast path on 1-D vectors (same arithmetic, fewer
        numpy calls); its activations and pre-activations are then stored 1-D."""
        return not self.batched and self._has_single_path()

    def _act(self, z: np.ndarray) -> np.ndarray:
        """tanh, then rounding to the stored-activation format."""
        return quantize(np.tanh(z), self.activation_dtype)

    def _reset(self) -> None:
        raise NotImplementedError

    def _step(self, a0: np.ndarray) -> np.ndarray:
        raise NotImplementedError

    def _has_single_path(self) -> bool:
        return False

    def _step1(self, a0: np.ndarray) -> np.ndarray:
        raise NotImplementedError


def vecmat(x: np.ndarray, w: np.ndarray) -> np.ndarray:
    """Batched row-vector times matrix: (P, n) @ (P, n, m) -> (P, m)."""
    return np.matmul(x[:, None, :], w)[:, 0, :]
