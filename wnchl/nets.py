"""Network shapes: neuron and synapse indexing, genome <-> rule table, parameter counts.

Conventions (docs/models.md):

- Neurons are numbered layer by layer, layer 0 (inputs) first.
- Synapses are numbered layer by layer; inside layer l (shape ``(n_{l-1}, n_l)``)
  pre-neuron ``i`` is major and post-neuron ``j`` minor: ``offset_l + i * n_l + j``.
- Rule tables have columns ``[η, A, B, C, D]``: ``(N, 5)`` for NcHL / WNcHL,
  ``(W, 5)`` for HL.

Genome order (what an ES sees): the rule table read row by row, keeping only
the *effective* entries of each row in column order. For NcHL / WNcHL an input
neuron has no ``B`` and an output neuron no ``A``; with a fixed η no row has η.
For HL every synapse keeps ``A, B, C, D`` (and η unless fixed).
"""

from __future__ import annotations

import numbers
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from wnchl.errors import WnchlError
from wnchl.limits import integer
from wnchl.vocab import MODELS

COLUMNS = ("eta", "A", "B", "C", "D")


def check_sizes(sizes: object) -> tuple[int, ...]:
    """Validate layer sizes: at least two layers, every size a positive integer."""
    # A string is iterable ("463" -> 4, 6, 3) and floats / bools convert: refuse them all.
    if isinstance(sizes, str | bytes) or not hasattr(sizes, "__iter__"):
        raise WnchlError(f"layer sizes must be a sequence of integers, got {sizes!r}")
    items = list(sizes)
    if not all(isinstance(s, numbers.Integral) and not isinstance(s, bool) for s in items):
        raise WnchlError(f"layer sizes must be integers, got {sizes!r}")
    out = tuple(int(s) for s in items)
    if len(out) < 2:
        raise WnchlError(f"a network needs at least an input and an output layer, got {out}")
    if any(s <= 0 for s in out):
        raise WnchlError(f"layer sizes must be positive, got {out}")
    return out


def check_model(model: str) -> str:
    if model not in MODELS:
        raise WnchlError(f"unknown model {model!r} (expected one of {', '.join(MODELS)})")
    return model


@dataclass(frozen=True)
class Net:
    """Layer sizes and everything derived from them."""

    sizes: tuple[int, ...]

    def __post_init__(self) -> None:
        object.__setattr__(self, "sizes", check_sizes(self.sizes))

    @property
    def n_layers(self) -> int:
        """Number of weight layers L (= len(sizes) - 1)."""
        return len(self.sizes) - 1

    @property
    def n_neurons(self) -> int:
        return sum(self.sizes)

    @property
    def n_synapses(self) -> int:
        return sum(a * b for a, b in zip(self.sizes[:-1], self.sizes[1:], strict=True))

    @cached_property
    def neuron_offsets(self) -> tuple[int, ...]:
        """Index of the first neuron of each layer, plus N at the end."""
        return tuple(int(x) for x in np.concatenate([[0], np.cumsum(self.sizes)]))

    @cached_property
    def synapse_offsets(self) -> tuple[int, ...]:
        """Index of the first synapse of each weight layer, plus W at the end."""
        per = [a * b for a, b in zip(self.sizes[:-1], self.sizes[1:], strict=True)]
        return tuple(int(x) for x in np.concatenate([[0], np.cumsum(per)]))

    def layer_slice(self, l: int) -> slice:
        """Neuron index range of layer l (0 = inputs)."""
        o = self.neuron_offsets
        return slice(o[l], o[l + 1])

    def neuron_mask(self, fixed_eta: bool) -> np.ndarray:
        """(N, 5) bool: which rule-table entries of NcHL are effective (evolved)."""
        mask = np.ones((self.n_neurons, 5), dtype=bool)
        mask[self.layer_slice(0), 2] = False  # inputs are never post-synaptic: no B
        mask[self.layer_slice(self.n_layers), 1] = False  # outputs are never pre: no A
        if fixed_eta:
            mask[:, 0] = False
        return mask

    def synapse_mask(self, fixed_eta: bool) -> np.ndarray:
        """(W, 5) bool: effective entries of the HL rule table."""
        mask = np.ones((self.n_synapses, 5), dtype=bool)
        if fixed_eta:
            mask[:, 0] = False
        return mask

    def table_shape(self, model: str) -> tuple[int, int]:
        return (self.n_synapses if check_model(model) == "hl" else self.n_neurons, 5)

    def mask(self, model: str, fixed_eta: bool) -> np.ndarray:
        if check_model(model) == "hl":
            return self.synapse_mask(fixed_eta)
        return self.neuron_mask(fixed_eta)


def genome_size(model: str, sizes: object, fixed_eta: bool) -> int:
    """Length of the ES genome: the number of effective rule parameters."""
    return int(Net(check_sizes(sizes)).mask(model, fixed_eta).sum())


def table_to_genome(model: str, sizes: object, rules: np.ndarray, fixed_eta: bool) -> np.ndarray:
    """Flatten the effective entries of a rule table into a genome (row-major)."""
    net = Net(check_sizes(sizes))
    rules = np.asarray(rules, dtype=np.float64)
    if rules.shape != net.table_shape(model):
        raise WnchlError(
            f"{model} rule table for sizes {net.sizes} must have shape "
            f"{net.table_shape(model)}, got {rules.shape}"
        )
    return rules[net.mask(model, fixed_eta)].copy()


def genome_to_table(
    model: str, sizes: object, genome: np.ndarray, fixed_eta: float | None
) -> np.ndarray:
    """Inverse of :func:`table_to_genome`. Ineffective entries are 0; η = fixed_eta if given."""
    net = Net(check_sizes(sizes))
    genome = np.asarray(genome, dtype=np.float64).ravel()
    mask = net.mask(model, fixed_eta is not None)
    if genome.size != int(mask.sum()):
        raise WnchlError(
            f"genome has {genome.size} values; {model} with sizes {net.sizes} and "
            f"{'fixed' if fixed_eta is not None else 'evolved'} η needs {int(mask.sum())}"
        )
    table = np.zeros(mask.shape)
    table[mask] = genome
    if fixed_eta is not None:
        table[:, 0] = fixed_eta
    return table


# --- parameter accounting (the paper's Table 1) ------------------------------------

# name: (sizes, fixed η) for the 8 networks of the paper's Table 1.
PAPER_NETS: dict[str, tuple[tuple[int, ...], float | None]] = {
    "vsr-biped-low": ((8, 8, 10), 0.1),
    "vsr-biped-medium": ((20, 20, 10), 0.1),
    "vsr-biped-high": ((29, 29, 10), 0.1),
    "vsr-worm-low": ((3, 3, 7), 0.1),
    "vsr-worm-medium": ((28, 28, 7), 0.1),
    "vsr-worm-high": ((31, 31, 7), 0.1),
    "ant-medium": ((28, 128, 64, 8), None),
    "ant-high": ((28, 256, 128, 8), None),
}

# The paper's own Table 1 figures, for side-by-side reporting.
PAPER_TABLE1 = {
    "vsr-biped-low": (576, 88),
    "vsr-biped-medium": (2400, 160),
    "vsr-biped-high": (4524, 214),
    "vsr-worm-low": (120, 46),
    "vsr-worm-medium": (3920, 196),
    "vsr-worm-high": (4712, 214),
    "ant-medium": (61440, 1140),
    "ant-high": (204800, 2100),
}


@dataclass(frozen=True)
class ParamCounts:
    """Parameter and memory counts of one network (docs/models.md, "Parameters" and "Memory")."""

    name: str
    sizes: tuple[int, ...]
    fixed_eta: bool
    hl: int  # 5W, or 4W with η fixed
    nchl_paper: int  # how the paper counts: 5N with η evolved, 3N + n_L with η fixed
    nchl_nominal: int  # 5N, or 4N with η fixed
    nchl_effective: int  # nominal - n_0 - n_L: the genome length
    ratio: float  # hl / nchl_paper, the paper's "Ratio" column
    mw: int
    mem_hl_values: int  # W weights + 5W rules
    mem_nchl_values: int  # W weights + 5N rules
    mem_wnchl_values: int  # 5N rules + M_w·N window
    bytes_per_value: int

    @property
    def mem_hl_bytes(self) -> int:
        return self.mem_hl_values * self.bytes_per_value

    @property
    def mem_nchl_bytes(self) -> int:
        return self.mem_nchl_values * self.bytes_per_value

    @property
    def mem_wnchl_bytes(self) -> int:
        return self.mem_wnchl_values * self.bytes_per_value

    def as_dict(self) -> dict:
        d = {k: getattr(self, k) for k in self.__dataclass_fields__}
        d["sizes"] = list(self.sizes)
        d.update(
            mem_hl_bytes=self.mem_hl_bytes,
            mem_nchl_bytes=self.mem_nchl_bytes,
            mem_wnchl_bytes=self.mem_wnchl_bytes,
        )
        return d


def param_counts(
    sizes: object, fixed_eta: bool, *, name: str = "", mw: int = 2, bytes_per_value: int = 4
) -> ParamCounts:
    """Count parameters and memory for one network (float32 values by default)."""
    mw = integer("mw", mw, lo=1)
    bytes_per_value = integer("bytes_per_value", bytes_per_value, lo=1)
    net = Net(check_sizes(sizes))
    n, w = net.n_neurons, net.n_synapses
    per_rule = 4 if fixed_eta else 5
    nominal = per_rule * n
    hl = per_rule * w
    paper = 3 * n + net.sizes[-1] if fixed_eta else 5 * n
    return ParamCounts(
        name=name,
        sizes=net.sizes,
        fixed_eta=fixed_eta,
        hl=hl,
        nchl_paper=paper,
        nchl_nominal=nominal,
        nchl_effective=nominal - net.sizes[0] - net.sizes[-1],
        ratio=hl / paper,
        mw=mw,
        mem_hl_values=w + 5 * w,
        mem_nchl_values=w + 5 * n,
        mem_wnchl_values=5 * n + mw * n,
        bytes_per_value=bytes_per_value,
    )


def table1(mw: int = 2, bytes_per_value: int = 4) -> list[ParamCounts]:
    """The paper's Table 1 networks, counted our way."""
    return [
        param_counts(sizes, eta is not None, name=name, mw=mw, bytes_per_value=bytes_per_value)
        for name, (sizes, eta) in PAPER_NETS.items()
    ]
