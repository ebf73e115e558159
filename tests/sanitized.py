"""C test drivers under address and undefined-behaviour sanitizers, for the kernels'
tests: one probe for the runtime, one way to build and run a driver that prints "ok"."""

from __future__ import annotations

import subprocess

import pytest

from wnchl import cbridge


def sanitizers_work() -> bool:
    """Whether the C compiler here has the -fsanitize=address,undefined runtime."""
    try:
        cbridge.build(
            {"t.c": "int main(void){return 0;}\n"},
            ["t.c"],
            kind="exe",
            output="t",
            flags=cbridge.SANITIZE,
        )
    except cbridge.BuildError:
        return False
    return True


def require_sanitizers() -> None:
    if not sanitizers_work():
        pytest.skip("the C compiler has no -fsanitize=address,undefined runtime")


def run_driver(files: dict[str, str], sources: list[str], output: str) -> None:
    """Build ``sources`` (strict warnings, sanitizers) and run it: it must print "ok"."""
    exe = cbridge.build(
        files, sources, kind="exe", output=output, flags=cbridge.SANITIZE + cbridge.STRICT
    )
    out = subprocess.run([str(exe)], capture_output=True, text=True)
    assert out.returncode == 0 and out.stdout.strip() == "ok", out.stdout + out.stderr
