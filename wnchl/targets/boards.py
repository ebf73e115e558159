"""Arduino boards by name, and whether an export's state and rules fit one (no toolchain).

``wnchl export --arduino [BOARD]`` names a board (default ``uno``); :func:`board_fit`
compares the export's state struct (RAM) and rule tables (flash) with the board's chip
from the layout alone, so the check runs without a cross toolchain. It cannot see the
code, the Arduino core or the stack: ``--target`` measures a whole firmware.
"""

from __future__ import annotations

from dataclasses import dataclass

from wnchl.codegen.generate import CModel, layout
from wnchl.targets.registry import TargetError, get_target
from wnchl.vocab import ARDUINO_BOARDS


@dataclass(frozen=True)
class Board:
    name: str  # the --arduino value
    title: str  # e.g. "Arduino Uno"
    target: str  # the chip, a wnchl.targets name


BOARDS = {
    "uno": Board("uno", "Arduino Uno", "atmega328p"),
    "nano": Board("nano", "Arduino Nano", "atmega328p"),
    "mega": Board("mega", "Arduino Mega 2560", "atmega2560"),
    "zero": Board("zero", "Arduino Zero", "cortex-m0plus"),
}
assert tuple(BOARDS) == ARDUINO_BOARDS


def get_board(name: str) -> Board:
    if name not in BOARDS:
        raise TargetError(f"unknown Arduino board {name!r} (known: {', '.join(BOARDS)})")
    return BOARDS[name]


@dataclass(frozen=True)
class BoardFit:
    """An export's state and rules against one board's RAM and flash (bytes)."""

    name: str  # the export
    board: Board
    state_bytes: int
    ram: int
    rule_bytes: int
    flash: int
    float64_refused: bool  # a float64 export on a chip whose double is 32-bit
    hints: tuple[str, ...]

    @property
    def fits(self) -> bool:
        return (
            not self.float64_refused
            and self.state_bytes <= self.ram
            and self.rule_bytes <= self.flash
        )

    @property
    def chip(self) -> str:
        return f"{self.board.title} ({self.board.target})"

    def line(self) -> str:
        """One line for the report and the library README."""
        verdict = "fits" if self.fits else "does NOT fit"
        return (
            f"{self.chip}: state {self.state_bytes} B of {self.ram} B RAM, rules "
            f"{self.rule_bytes} B of {self.flash} B flash: {verdict} (code, the Arduino "
            "core and the stack come on top)"
        )

    def warning(self) -> str | None:
        """A clear one-line warning when the export cannot run on the board, else None."""
        if self.float64_refused:
            return (
                f"warning: {self.name} is float64, which {self.chip} cannot run (its double "
                "is 32-bit): export with --dtype float32"
            )
        what = []
        if self.state_bytes > self.ram:
            what.append(
                f"its state needs {self.state_bytes} B of RAM and the board has {self.ram} B "
                f"({self.state_bytes - self.ram} B over)"
            )
        if self.rule_bytes > self.flash:
            what.append(
                f"its rules need {self.rule_bytes} B of flash and the board has {self.flash} B"
            )
        if not what:
            return None
        hint = f"; try {' or '.join(self.hints)}" if self.hints else ""
        return f"warning: {self.name} does not fit the {self.chip}: {', '.join(what)}{hint}"


def state_bytes_on(cm: CModel, family: str) -> int:
    """sizeof(NAME_state_t) on a chip family: AVR packs and has a 32-bit double."""
    lay = layout(cm)
    act = {"int8": 1, "int16": 2}.get(cm.activation_dtype)
    if family == "avr":
        return lay.state_bytes(4, act, packed=True)
    return lay.state_bytes(4 if cm.dtype == "float32" else 8, act)


def window_hints(cm: CModel) -> list[str]:
    """What shrinks a WNcHL state: int8 stored activations, a smaller window."""
    hints = []
    if cm.model == "wnchl" and cm.activation_dtype != "int8":
        hints.append("--activation-dtype int8")
    if cm.model == "wnchl" and (cm.mw or 0) > 1:
        hints.append("a smaller --mw")
    return hints


def board_fit(cm: CModel, board: str | Board) -> BoardFit:
    """State (RAM) and rule tables (flash) of ``cm`` on ``board``, from the layout."""
    b = get_board(board) if isinstance(board, str) else board
    t = get_target(b.target)
    assert t.ram is not None and t.flash is not None
    bpv = 4 if cm.dtype == "float32" or t.family == "avr" else 8
    state = state_bytes_on(cm, t.family)
    rules = layout(cm).rule_values * bpv
    hints = []
    if state > t.ram:
        hints += window_hints(cm)
        bigger = [
            o.name
            for o in BOARDS.values()
            if (get_target(o.target).ram or 0) >= state and o.target != b.target
        ]
        if bigger:
            hints.append(f"--arduino {bigger[0]}")
    return BoardFit(
        name=cm.name,
        board=b,
        state_bytes=state,
        ram=t.ram,
        rule_bytes=rules,
        flash=t.flash,
        float64_refused=cm.dtype == "float64" and not t.float64_ok,
        hints=tuple(hints),
    )
