"""What a task's inputs and outputs are: one :class:`Signal` per observation and action value.

A task describes, in the controller's order, which sensor each observation comes from
(its unit, the range the controller sees, how the raw reading is scaled) and which
actuator each action drives (how the action in [-1, 1] maps onto the command). The
export turns these into the Arduino example sketch and the library's README, so
firmware feeds the controller what it was trained on instead of zeros.

``scale`` is a small expression in ``x`` (the raw reading for an input, the controller's
action for an output) over numbers, ``+ - * /``, parentheses and ``tanh sin cos exp
sqrt``: :func:`evaluate` computes it in Python (the tests compare it with the task's own
observations), :func:`to_c` writes it as C.
"""

from __future__ import annotations

import ast
import math
import re
from dataclasses import dataclass

from wnchl.errors import WnchlError

FUNCTIONS = ("tanh", "sin", "cos", "exp", "sqrt")
_TOKEN = re.compile(
    r"\s*(?:(?P<num>(?:\d+\.\d*|\.\d+|\d+)(?:[eE][-+]?\d+)?)|(?P<name>[A-Za-z_]\w*)|(?P<op>[-+*/()]))"
)


@dataclass(frozen=True)
class Signal:
    """One observation or action value.

    Attributes:
        name: short name, e.g. ``"vx"``, ``"hip_1"``, ``"v3.area"``.
        what: the sensor or actuator, in words.
        unit: unit of the raw reading (input) or of the actuator command (output).
        low, high: inputs: the range of the value the controller gets (after ``scale``);
            outputs: the range of the command (the action itself is clipped to [-1, 1]).
        scale: input: raw reading ``x`` -> controller input; output: action ``x`` ->
            command (see the module doc for the syntax).
        neutral: a resting robot's raw reading (inputs): what the example sketch feeds
            until the user plugs a sensor in.
    """

    name: str
    what: str
    unit: str
    low: float
    high: float
    scale: str = "x"
    neutral: float = 0.0

    def __post_init__(self) -> None:
        _tokens(self.scale)  # a bad expression fails where the task defines it


def _tokens(expr: str) -> list[tuple[str, str]]:
    out, pos = [], 0
    text = expr.rstrip()
    while pos < len(text):
        m = _TOKEN.match(text, pos)
        if m is None:
            raise WnchlError(f"signal scale {expr!r}: unexpected {text[pos:].strip()[:10]!r}")
        kind = m.lastgroup or ""
        value = m.group(kind)
        if kind == "name" and value != "x" and value not in FUNCTIONS:
            raise WnchlError(f"signal scale {expr!r}: unknown name {value!r}")
        out.append((kind, value))
        pos = m.end()
    _check_tree(expr, " ".join(v for _, v in out))
    return out


_NODES = (ast.Expression, ast.BinOp, ast.UnaryOp, ast.Constant, ast.Name, ast.Call, ast.Load)
_OPS = (ast.Add, ast.Sub, ast.Mult, ast.Div, ast.USub, ast.UAdd)


def _check_tree(expr: str, code: str) -> None:
    """Only arithmetic on x and the listed functions of one argument (so C reads it alike)."""
    try:
        tree = ast.parse(code, mode="eval")
    except SyntaxError:
        raise WnchlError(f"signal scale {expr!r}: not an expression") from None
    for node in ast.walk(tree):
        ok = isinstance(node, _NODES + _OPS)
        if isinstance(node, ast.BinOp | ast.UnaryOp):
            ok = isinstance(node.op, _OPS)
        elif isinstance(node, ast.Call):
            ok = isinstance(node.func, ast.Name) and len(node.args) == 1 and not node.keywords
        if not ok:
            raise WnchlError(f"signal scale {expr!r}: only + - * / ( ) and {FUNCTIONS}")


def evaluate(expr: str, x: float) -> float:
    """``expr`` at ``x`` in float64 (only the tokens of the grammar reach ``eval``)."""
    code = " ".join(v for _, v in _tokens(expr))
    env = {f: getattr(math, f) for f in FUNCTIONS}
    return float(eval(code, {"__builtins__": {}}, {**env, "x": float(x)}))


def to_c(expr: str, real: str = "float") -> str:
    """``expr`` as a C expression over ``x`` in ``real`` (float: ``1.5f``, ``tanhf``)."""
    sfx = "f" if real == "float" else ""
    out, prev = "", ""
    for kind, v in _tokens(expr):
        if kind == "num":
            tok = (v if ("." in v or "e" in v.lower()) else v + ".0") + sfx
        elif kind == "name" and v != "x":
            tok = v + sfx
        else:
            tok = v
        glued = prev in FUNCTIONS or prev == "(" or v == ")"
        out += tok if not out or glued else " " + tok
        prev = v
    return out


def generic(n: int, kind: str) -> tuple[Signal, ...]:
    """Inputs / outputs of a task that does not describe its own: index only."""
    if kind == "input":
        return tuple(
            Signal(f"in{i}", f"observation {i}", "", -math.inf, math.inf) for i in range(n)
        )
    return tuple(Signal(f"out{i}", f"action {i}", "", -1.0, 1.0) for i in range(n))


def describe(signals: tuple[Signal, ...], kind: str) -> str:
    """A Markdown table of ``signals`` (the library README, docs)."""
    head = "raw reading (unit) -> controller input" if kind == "input" else "action x -> command"
    lines = [
        f"| # | name | {'sensor' if kind == 'input' else 'actuator'} | unit | {head} | range |",
        "|---:|---|---|---|---|---|",
    ]
    for i, s in enumerate(signals):
        lines.append(
            f"| {i} | {s.name} | {s.what} | {s.unit or '-'} | `{s.scale}` | "
            f"[{_num(s.low)}, {_num(s.high)}] |"
        )
    return "\n".join(lines) + "\n"


def _num(v: float) -> str:
    if math.isinf(v):
        return "-inf" if v < 0 else "inf"
    return f"{v:g}"
