"""The ``wnchl`` command line. Each subcommand lives in ``wnchl/commands/<name>.py``.

A command module exposes ``add_parser(subparsers)``, which registers its parser and
sets ``func`` (a callable taking the parsed args and returning an exit code).
User mistakes raise :class:`~wnchl.errors.WnchlError` and are printed as one line.
"""

from __future__ import annotations

import _thread
import contextlib
import importlib
import os
import signal
import sys
import time
from collections.abc import Callable
from typing import Any

from wnchl.errors import WnchlError

TYPE_CHECKING = False  # argparse and typing load inside main(), where Ctrl-C is handled
if TYPE_CHECKING:
    import argparse
    from typing import NoReturn

# Order = order in `wnchl --help`.
COMMANDS = [
    "params",
    "train",
    "eval",
    "plot",
    "export",
    "verify",
    "render",
    "experiment",
    "zoo",
    "pick",
]


def build_parser() -> argparse.ArgumentParser:
    import argparse

    from wnchl import __version__

    class Parser(argparse.ArgumentParser):
        """argparse with its usage errors on one line (``wnchl eval: error: ...``), exit 2."""

        def error(self, message: str) -> NoReturn:
            self.exit(2, f"{self.prog}: error: {_one_line(message)}\n")

    parser = Parser(
        prog="wnchl",
        description="Evolve plastic neural controllers (HL / NcHL / WNcHL) and export them as C.",
    )
    parser.add_argument("--version", action="version", version=f"wnchl {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMANDS:
        importlib.import_module(f"wnchl.commands.{name}").add_parser(sub)
    return parser


class Terminated(KeyboardInterrupt):
    """SIGTERM (``kill``, ``timeout``, a batch scheduler's stop) stops a command as Ctrl-C
    does: a training run writes its checkpoint and says how to resume it."""


_TERMINATED = [False]  # set by the handler: a command that caught the stop returns 130
_OWNER = [0]  # the pid that installed the handler


def _on_sigterm(signum: int, frame: object) -> None:
    if os.getpid() != _OWNER[0]:  # a forked worker before its own reset: just end
        signal.signal(signal.SIGTERM, signal.SIG_DFL)
        os.kill(os.getpid(), signal.SIGTERM)
        return
    _TERMINATED[0] = True
    raise Terminated


def _send_later(pid: int, signum: int) -> None:
    time.sleep(0.002)
    os.kill(pid, signum)


def _redeliver(default: Callable[[Any], object]) -> Callable[[Any], object]:
    """An unraisable hook for main(): Python swallows an exception raised where it cannot
    propagate, as a Ctrl-C (or SIGTERM's stop) that lands in a weakref callback while a
    module imports ("Exception ignored in ... _get_module_lock"). Such a stop is sent
    again a moment later from another thread (sent from here, its handler would raise
    inside this hook, and be swallowed again), so it lands at an ordinary line of the
    main thread; anything else goes to Python's own hook."""

    def hook(unraisable: Any) -> None:
        exc = unraisable.exc_value
        if not isinstance(exc, KeyboardInterrupt):
            default(unraisable)
            return
        signum = signal.SIGTERM if isinstance(exc, Terminated) else signal.SIGINT
        # A bare thread: threading's start() waits for it, and the signal it sends would
        # then land in that wait, inside this hook.
        _thread.start_new_thread(_send_later, (os.getpid(), signum))

    return hook


def _stopped(name: list[str]) -> int:
    word = "terminated" if _TERMINATED[0] else "interrupted"
    print(f"{' '.join(name)}: {word}", file=sys.stderr)
    return 130


def _caused_by_stop(exc: BaseException) -> bool:
    """Whether ``exc`` was raised because of a Ctrl-C or SIGTERM's stop (its causes)."""
    seen = set()
    cur: BaseException | None = exc
    while cur is not None and id(cur) not in seen:
        if isinstance(cur, KeyboardInterrupt):
            return True
        seen.add(id(cur))
        cur = cur.__cause__
    return False


def main(argv: list[str] | None = None) -> int:
    """Run one command; user mistakes -> one line and exit 2, Ctrl-C -> exit 130,
    SIGTERM -> the same clean stop and exit 143 (128 + SIGTERM, as a shell reports it)."""
    name = ["wnchl"]
    _TERMINATED[0] = False
    previous = signal.getsignal(signal.SIGTERM)
    installed = False
    if previous is not signal.SIG_IGN:  # an ignored SIGTERM stays ignored, as SIGINT does
        try:
            signal.signal(signal.SIGTERM, _on_sigterm)
            installed = True
            _OWNER[0] = os.getpid()
        except ValueError:  # main() called from a thread other than the main one
            pass
    unraisable = sys.unraisablehook
    sys.unraisablehook = _redeliver(unraisable)
    try:
        rc = _run(argv, name)
    except KeyboardInterrupt:  # at any point, also while the command modules import
        rc = _stopped(name)
    except BrokenPipeError:  # `wnchl params | head -1`: the reader left; say nothing more
        with contextlib.suppress(OSError):
            os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        rc = 141
    except Exception as exc:
        # Python 3.11 turns a Ctrl-C that lands in a class's __set_name__ (a module's
        # class body, while it imports) into a RuntimeError caused by it.
        if not _caused_by_stop(exc):
            raise
        rc = _stopped(name)
    finally:
        sys.unraisablehook = unraisable
        if installed:  # (None: a handler not set from Python; the default is the nearest)
            signal.signal(signal.SIGTERM, signal.SIG_DFL if previous is None else previous)
    # A command that stops cleanly (train: checkpoint written) catches the stop itself;
    # one that swallowed it somewhere still reports it.
    return 143 if _TERMINATED[0] and rc in (0, 130) else rc


def _run(argv: list[str] | None, name: list[str]) -> int:
    import argparse

    parser = build_parser()
    args, extra = parser.parse_known_args(argv)
    if extra:  # say it in the command's name (`wnchl eval: error: ...`), as its own errors
        commands = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
        where = commands.choices.get(getattr(args, "command", None) or "", parser)
        where.error(f"unrecognized arguments: {' '.join(extra)}")
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    name.append(args.command)
    prog = " ".join(name)
    from wnchl.provenance import command

    try:
        with command(["wnchl", *(sys.argv[1:] if argv is None else argv)]):  # for run dirs
            return int(args.func(args) or 0)
    except WnchlError as exc:
        print(f"{prog}: error: {_one_line(str(exc))}", file=sys.stderr)
        return 2
    except OSError as exc:  # an unwritable --out, a full disk, a missing directory...
        if isinstance(exc, BrokenPipeError):
            raise
        where = f": {exc.filename}" if exc.filename else ""
        print(f"{prog}: error: {exc.strerror or exc}{where}", file=sys.stderr)
        return 2
    except MemoryError:
        print(
            f"{prog}: error: out of memory (a setting asks for more than this machine has)",
            file=sys.stderr,
        )
        return 2


def _one_line(text: str) -> str:
    return " ".join(text.split("\n"))


if __name__ == "__main__":
    sys.exit(main())
