"""Optional experiment trackers, fed from the same per-generation record as ``log.jsonl``.

``wnchl train --tensorboard`` writes TensorBoard scalars to ``RUN/tensorboard/``
(``tensorboard --logdir RUN``); ``--wandb`` logs to Weights & Biases (``WANDB_MODE=offline``
keeps it on disk under ``RUN/wandb/``; ``WANDB_PROJECT`` names the project, default
``wnchl``). Both are extras: ``pip install 'wnchl[tensorboard]'`` / ``'wnchl[wandb]'``.

The TensorBoard writer is tensorboardX: a small pure-Python package (numpy, protobuf,
packaging) that writes the event files TensorBoard reads. ``torch.utils.tensorboard``
writes the same files but needs PyTorch (hundreds of MB) and the ``tensorboard`` package
itself; wnchl has no other use for either.

A tracker never changes a run: a resumed run logs on from its checkpoint's generation
(TensorBoard shows a generation logged twice, before and after a crash, at its last
value; W&B resumes the same run, its id derived from the run's first session).
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path
from typing import Any

from wnchl.errors import ConfigError, WnchlError


class TrackerError(WnchlError):
    """A tracker that cannot start (W&B without a login, ...): one line, the run kept."""


FITNESS_KEYS = ("best", "mean", "std", "min", "best_so_far")
TIME_KEYS = ("gen_time", "wall_time")
COUNT_KEYS = ("evaluations", "env_steps")


def tag(key: str) -> str:
    """TensorBoard tag of a log record key: fitness/..., time/..., budget/..., test/...
    (the held-out tests of --test-every: test_mean, test_std), es/..."""
    if key.startswith("test_"):
        return f"test/{key[5:]}"
    if key in FITNESS_KEYS:
        return f"fitness/{key}"
    if key in TIME_KEYS:
        return f"time/{key}"
    if key in COUNT_KEYS:
        return f"budget/{key}"
    return f"es/{key}"


def scalars(record: dict[str, Any]) -> dict[str, float]:
    """The numbers of a log record (``gen`` is the step, not a scalar)."""
    return {
        k: float(v)
        for k, v in record.items()
        if k != "gen" and isinstance(v, int | float) and not isinstance(v, bool)
    }


class TensorBoard:
    """Scalars per generation in ``run_dir/tensorboard`` (tensorboardX)."""

    def __init__(self, run_dir: Path, config: dict[str, Any]) -> None:
        from tensorboardX import SummaryWriter

        self.writer = SummaryWriter(logdir=str(Path(run_dir) / "tensorboard"), flush_secs=30)
        self.writer.add_text(
            "config", "    " + "\n    ".join(f"{k} = {v!r}" for k, v in config.items())
        )

    def log(self, record: dict[str, Any]) -> None:
        for key, value in scalars(record).items():
            self.writer.add_scalar(tag(key), value, global_step=int(record["gen"]))

    def close(self) -> None:
        self.writer.close()


class WandB:
    """One Weights & Biases run per training run (resumed with it)."""

    def __init__(self, run_dir: Path, config: dict[str, Any]) -> None:
        import wandb

        from wnchl.provenance import read

        first = read(run_dir)["sessions"][0]
        seed = f"{Path(run_dir).resolve()}|{first['host']}|{first['started']}"
        try:
            self.run = wandb.init(
                project=os.environ.get("WANDB_PROJECT", "wnchl"),
                name=Path(run_dir).name,
                id=hashlib.sha256(seed.encode()).hexdigest()[:16],
                resume="allow",
                dir=str(run_dir),
                config=config,
                reinit="create_new",
            )
        except Exception as exc:  # noqa: BLE001 - no login, no network, a bad project...
            # The run directory already holds its first checkpoint: say how to go on.
            reason = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
            raise TrackerError(
                f"--wandb: {reason} (`wandb login`, or WANDB_MODE=offline to keep it in "
                f"RUN/wandb); the run is resumable: wnchl train --resume {run_dir} "
                "[--no-wandb]"
            ) from None

    def log(self, record: dict[str, Any]) -> None:
        self.run.log({tag(k): v for k, v in scalars(record).items()}, step=int(record["gen"]))

    def close(self) -> None:
        self.run.finish()


EXTRAS = {"tensorboard": ("tensorboardX", TensorBoard), "wandb": ("wandb", WandB)}


def check_installed(names: list[str]) -> None:
    """A one-line error now (before any training) when a tracker's package is missing."""
    import importlib.util

    for name in names:
        module, _ = EXTRAS[name]
        if importlib.util.find_spec(module) is None:
            raise ConfigError(f"--{name} needs {module}: pip install 'wnchl[{name}]'")


class Trackers:
    """The trackers a run asked for; :meth:`log` each record after it is in the log."""

    def __init__(self, names: list[str], run_dir: Path, config: dict[str, Any]) -> None:
        check_installed(names)
        self.open: list[Any] = []
        try:
            for name in names:
                self.open.append(EXTRAS[name][1](run_dir, config))
        except BaseException:
            self.close()
            raise

    def log(self, record: dict[str, Any]) -> None:
        for t in self.open:
            t.log(record)

    def close(self) -> None:
        while self.open:
            self.open.pop().close()
