"""Progress of a long command: one helper, the same ``--progress`` modes everywhere.

Modes (:data:`wnchl.vocab.PROGRESS`):

- ``auto`` (every command's default): a bar when the bar's stream (stderr) is a
  terminal, nothing otherwise, so logs and pipes stay clean;
- ``bar``: a tqdm bar on stderr, ``desc: 45%|████   | 45/100 [00:10<00:12, 4.5 ep/s]``
  (N/M, elapsed < ETA, rate);
- ``lines``: a plain line on stderr at every tenth of the work, with N/M and the ETA;
- ``off``: nothing.

``wnchl train`` (and the runs of ``wnchl experiment``) keep their own per-generation
display in ``wnchl.train``: it reports fitness, not only progress, and prints lines
when stdout is not a terminal (the run's log).
"""

from __future__ import annotations

import sys
import time
from typing import IO, TYPE_CHECKING, Any

from wnchl.vocab import PROGRESS, choose

if TYPE_CHECKING:
    import numpy as np

    from wnchl.tasks.runner import Controller


def resolve(mode: str, stream: IO[str] | None = None) -> str:
    """``bar``, ``lines`` or ``off``: what ``mode`` means on ``stream`` (default stderr)."""
    choose("progress mode", mode, PROGRESS)
    if mode != "auto":
        return mode
    stream = stream if stream is not None else sys.stderr
    isatty = getattr(stream, "isatty", None)
    return "bar" if isatty is not None and isatty() else "off"


def _clock(seconds: float) -> str:
    s = int(round(seconds))
    h, rest = divmod(s, 3600)
    m, s = divmod(rest, 60)
    return f"{h}:{m:02d}:{s:02d}" if h else f"{m:02d}:{s:02d}"


class Progress:
    """``total`` units of work shown as ``mode`` says; use as a context manager.

    Args:
        total: units of work (episodes, steps, generations); > 0.
        desc: what is being done, e.g. ``"eval ant-medium"``.
        unit: the unit's short name (``"ep"``, ``"step"``, ``"gen"``).
        mode: one of :data:`wnchl.vocab.PROGRESS`.
        stream: where the display goes (default stderr).
        initial: work already done (a resumed experiment), counted but not timed.
    """

    def __init__(
        self,
        total: int,
        *,
        desc: str,
        unit: str,
        mode: str = "auto",
        stream: IO[str] | None = None,
        initial: int = 0,
    ) -> None:
        self.stream = stream if stream is not None else sys.stderr
        self.mode = resolve(mode, self.stream)
        self.total = max(1, int(total))
        self.desc, self.unit = desc, unit
        self.n = self._start_n = int(initial)
        self._t0 = time.monotonic()
        self._tenth = (10 * self.n) // self.total
        self._bar: Any = None
        if self.mode == "bar":
            from tqdm import tqdm

            self._bar = tqdm(
                total=self.total,
                initial=self.n,
                desc=desc,
                unit=unit,
                file=self.stream,
                dynamic_ncols=True,
                leave=False,
                mininterval=0.25,
            )

    def update(self, n: int = 1) -> None:
        """``n`` more units done."""
        self.set(self.n + n)

    def set(self, n: int) -> None:
        """``n`` units done in all (never more than the total)."""
        n = min(int(n), self.total)
        if n <= self.n:
            return
        step, self.n = n - self.n, n
        if self._bar is not None:
            self._bar.update(step)
        elif self.mode == "lines":
            tenth = (10 * n) // self.total
            if tenth > self._tenth or n == self.total:
                self._tenth = tenth
                print(self.line(), file=self.stream, flush=True)

    def eta(self) -> float | None:
        """Seconds left at the rate so far (None before the first timed unit)."""
        done = self.n - self._start_n
        if done <= 0:
            return None
        return (time.monotonic() - self._t0) / done * (self.total - self.n)

    def line(self) -> str:
        """``desc: N/M unit (P %), mm:ss elapsed, ETA mm:ss``."""
        eta = self.eta()
        return (
            f"{self.desc}: {self.n}/{self.total} {self.unit} ({100 * self.n / self.total:.0f} %), "
            f"{_clock(time.monotonic() - self._t0)} elapsed, "
            f"ETA {'?' if eta is None else _clock(eta)}"
        )

    def write(self, message: str) -> None:
        """Print ``message`` on stdout without breaking the bar."""
        if self._bar is not None:
            self._bar.write(message, file=sys.stdout)
        else:
            print(message, flush=True)

    def close(self) -> None:
        if self._bar is not None:
            self._bar.close()
            self._bar = None

    def __enter__(self) -> Progress:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class Ticking:
    """A controller that advances ``progress`` by one unit per ``step`` (and is otherwise
    the controller it wraps: attributes such as ``activations`` pass through)."""

    def __init__(self, controller: Controller, progress: Progress | None) -> None:
        self._ctrl = controller
        self._progress = progress

    def controller(self, *args: Any, **kwargs: Any) -> Ticking:
        """Already a controller (code that accepts a policy or a controller calls this)."""
        return self

    def reset(self) -> None:
        self._ctrl.reset()

    def step(self, obs: np.ndarray) -> np.ndarray:
        action = self._ctrl.step(obs)
        if self._progress is not None:
            self._progress.update()
        return action

    def __getattr__(self, name: str) -> Any:
        if name == "_ctrl":  # not set yet (copy, pickle): no recursion
            raise AttributeError(name)
        return getattr(self._ctrl, name)
