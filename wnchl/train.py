"""The training loop: config, JSONL log records, best policy, checkpoints, resume.

The run directory (its files, lock and crash-safe write order) is :mod:`wnchl.rundir`.
``train(cfg)`` runs a fresh run; ``resume(run_dir)`` continues one exactly: the
log and best policy of an interrupted-and-resumed run equal those of an
uninterrupted one with the same seed (wall times aside). Ctrl-C stops after
writing a checkpoint of the last completed generation.
"""

from __future__ import annotations

import dataclasses
import difflib
import importlib
import json
import math
import os
import re
import sys
import time
import tomllib
from collections.abc import Callable
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from wnchl import heldout, provenance
from wnchl.checkpoint import Checkpoint, encode, read_checkpoint
from wnchl.errors import ConfigError, WnchlError
from wnchl.es import STRATEGIES, make_strategy
from wnchl.evaluate import EvalSpec, evaluate_population
from wnchl.limits import (
    MAX_CONFIG_BYTES,
    MAX_EPISODES,
    MAX_INT,
    MAX_POP,
    check_mw,
    check_workers,
    cores,
)
from wnchl.nets import table_to_genome
from wnchl.parallel import BACKENDS, make_backend
from wnchl.portfolio import KEYS as PORTFOLIO_KEYS
from wnchl.rundir import (  # noqa: F401 - the run file names are part of this module's API
    BEST,
    CHECKPOINT,
    CONFIG_JSON,
    CONFIG_TOML,
    LOG,
    RECOMMENDED,
    START,
    RunDir,
    read_log,
)
from wnchl.trackers import Trackers, check_installed
from wnchl.vocab import ACTIVATION_DTYPES, ARITHMETICS, FIXED_ACTIVATION_DTYPES, MODELS

if TYPE_CHECKING:
    from wnchl.policy import Policy

DEFAULT_GENS = 500
# Keys that only stop a run earlier or later: a resume may change them (to extend a run).
LIMIT_KEYS = ("gens", "max_evals")
# Keys that only change how a run is executed, never its results: they may differ on resume.
# (The held-out tests score the run's solutions without touching its search.)
EXECUTION_KEYS = (
    "workers",
    "backend",
    "address",
    "out",
    "progress",
    "checkpoint_every",
    "tensorboard",
    "wandb",
    "test_every",
    "test_episodes",
)


@dataclass
class TrainConfig:
    """Every setting of a run; each one is a ``--flag`` and a config-file key.

    Strategy settings left as None take the strategy's default (paper values:
    es1 pop 40, σ 0.35; es2 pop 500, σ 0.1, lr 0.2, decays 0.995 / 0.999).
    """

    task: str = ""
    model: str = "nchl"
    mw: int | None = None
    es: str = "es1"
    pop: int | None = None
    gens: int | None = None  # None: 500, or no limit when max_evals is set
    max_evals: int | None = None  # budget in evaluations (episodes); a generation never exceeds it
    sigma: float | None = None
    lr: float | None = None
    lr_decay: float | None = None
    sigma_decay: float | None = None
    lr_min: float | None = None
    sigma_min: float | None = None
    parents: int | None = None
    init_range: float | None = None
    init_std: float | None = None
    elite_reeval: bool | None = None
    recommend: str | None = None  # es1: "elite" (default) or "mean" (wnchl.es.es1)
    init_policy: str | None = None  # warm start: the search starts at this policy's genome
    max_speed: float | None = None
    momentum: float | None = None
    sigma_lr: float | None = None
    sigma_max_change: float | None = None
    weight_decay: float | None = None
    beta1: float | None = None
    beta2: float | None = None
    seed: int = 0
    episodes: int = 1
    max_steps: int | None = None
    eta: float | None = None  # None = the task's own setting (VSR: fixed 0.1; Ant: evolved)
    input_activation: str = "tanh"
    w0: str = "zeros"
    arithmetic: str = "float"  # "fixed": evolve the integer controller (wnchl.fixedpoint)
    activation_dtype: str | None = None  # stored activations; None = float, or int8 if fixed
    workers: int = 1
    backend: str = "process"
    address: str | None = None
    out: str = "runs/run"
    checkpoint_every: int = 1
    retry: bool = True
    plugins: list[str] = field(default_factory=list)
    task_kwargs: dict[str, Any] = field(default_factory=dict)
    tensorboard: bool = False  # also log each generation to RUN/tensorboard (wnchl.trackers)
    wandb: bool = False  # also log each generation to Weights & Biases
    # Held-out tests every N evaluations (wnchl.heldout; None or 0: none): test_scores.jsonl
    # and best_tested.policy; the episodes are as long as training's and not in the budget.
    # A --gens limit that stops the run first leaves the later marks untested.
    test_every: int | None = None
    test_episodes: int = 20

    def trackers(self) -> list[str]:
        return [n for n in ("tensorboard", "wandb") if getattr(self, n)]

    def gen_limit(self) -> int | None:
        """The generation limit: ``gens``; else 500, or none when a ``max_evals`` budget is set."""
        if self.gens is not None:
            return self.gens
        return None if self.max_evals is not None else DEFAULT_GENS

    def strategy_params(self) -> dict[str, Any]:
        """The strategy's hyper-parameters (None = the strategy's default)."""
        return {_STRATEGY_ARG.get(k, k): getattr(self, k) for k in STRATEGY_KEYS}

    def eval_spec(self) -> EvalSpec:
        return EvalSpec(
            task=self.task,
            model=self.model,
            episodes=self.episodes,
            mw=self.mw,
            eta=self.eta,
            input_activation=self.input_activation,
            w0=self.w0,
            arithmetic=self.arithmetic,
            activation_dtype=self.activation_dtype,
            policy_seed=self.seed,
            max_steps=self.max_steps,
            env_seed=self.seed,
            task_kwargs=dict(self.task_kwargs),
            plugins=tuple(self.plugins),
        )

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


# Config keys that are strategy hyper-parameters (``pop`` is the strategies' ``popsize``).
STRATEGY_KEYS = (
    "pop",
    "sigma",
    "lr",
    "lr_decay",
    "sigma_decay",
    "lr_min",
    "sigma_min",
    "parents",
    "init_range",
    "init_std",
    "elite_reeval",
    "recommend",
    "max_speed",
    "momentum",
    "sigma_lr",
    "sigma_max_change",
    "weight_decay",
    "beta1",
    "beta2",
)
_STRATEGY_ARG = {"pop": "popsize"}
_FIELDS = {f.name: f for f in fields(TrainConfig)}
_TYPES: dict[str, tuple[type, ...]] = {
    "int": (int,),
    "float": (int, float),
    "str": (str,),
    "bool": (bool,),
    "list[str]": (list,),
    "dict[str, Any]": (dict,),
}


def _check_value(key: str, value: Any) -> Any:
    """Type-check one config value against its field annotation."""
    ann = str(_FIELDS[key].type).replace(" | None", "")
    optional = "None" in str(_FIELDS[key].type)
    if value is None:
        if optional:
            return None
        raise ConfigError(f"config key {key!r} cannot be empty")
    want = _TYPES[ann]
    if isinstance(value, bool) and ann != "bool":
        raise ConfigError(f"config key {key!r} must be {ann}, got {value!r}")
    if not isinstance(value, want):
        raise ConfigError(f"config key {key!r} must be {ann}, got {value!r}")
    if ann == "float":
        assert isinstance(value, (int, float))  # _TYPES["float"], checked just above
        value = float(value)
        if not math.isfinite(value):
            raise ConfigError(f"config key {key!r} must be finite, got {value!r}")
    if ann == "list[str]" and not all(isinstance(v, str) for v in value):
        raise ConfigError(f"config key {key!r} must be a list of strings, got {value!r}")
    if ann == "dict[str, Any]" and not all(isinstance(k, str) for k in value):
        raise ConfigError(f"config key {key!r} must be a table with string keys")
    _check_plain(key, value)  # what the run directory's config.toml can hold
    return value


def _check_plain(where: str, v: Any) -> None:
    """A value config.toml / config.json can write and read back unchanged."""
    if isinstance(v, bool):
        return
    if isinstance(v, int):
        if abs(v) > MAX_INT:
            raise ConfigError(f"config key {where!r}: {v} is out of the 64-bit integer range")
    elif isinstance(v, float):
        if not math.isfinite(v):
            raise ConfigError(f"config key {where!r} must be finite, got {v!r}")
    elif isinstance(v, str):
        try:
            v.encode("utf-8")
        except UnicodeEncodeError:
            raise ConfigError(f"config key {where!r}: not valid Unicode text") from None
    elif isinstance(v, list):
        for i, x in enumerate(v):
            _check_plain(f"{where}[{i}]", x)
    elif isinstance(v, dict):
        for k, x in v.items():
            _check_plain(f"{where}.{k}", k)
            _check_plain(f"{where}.{k}", x)
    else:
        what = "null" if v is None else type(v).__name__
        raise ConfigError(f"config key {where!r}: {what} values are not supported")


def make_config(values: dict[str, Any], *, source: str = "config") -> TrainConfig:
    """Build and validate a config from a flat dict (unknown keys and bad values raise)."""
    for key in values:
        if key not in _FIELDS:
            close = difflib.get_close_matches(key, list(_FIELDS), n=1)
            hint = f" (did you mean {close[0]!r}?)" if close else ""
            raise ConfigError(f"{source}: unknown key {key!r}{hint}")
    cfg = TrainConfig(**{k: _check_value(k, v) for k, v in values.items()})
    validate(cfg)
    return cfg


def load_config_file(path: str | os.PathLike) -> dict[str, Any]:
    """Read a TOML (or JSON) run config into a flat dict (``[task_kwargs]`` stays a table)."""
    p = Path(path)
    try:
        with open(p, "rb") as fh:
            text = fh.read(MAX_CONFIG_BYTES + 1)  # /dev/zero must not fill the memory
    except OSError as exc:
        raise ConfigError(f"cannot read config {p}: {exc.strerror or exc}") from None
    if len(text) > MAX_CONFIG_BYTES:
        raise ConfigError(f"{p}: larger than {MAX_CONFIG_BYTES} bytes; not a run config")
    try:
        data = json.loads(text) if p.suffix == ".json" else tomllib.loads(text.decode())
    except (ValueError, RecursionError) as exc:  # TOML / JSON / UTF-8 errors are ValueErrors
        why = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise ConfigError(f"{p}: invalid config file ({why})") from None
    if not isinstance(data, dict):
        raise ConfigError(f"{p}: a config file must hold a table of keys")
    for key in data:  # check now so the message names the file (a portfolio's keys too)
        if key not in _FIELDS and key not in PORTFOLIO_KEYS:
            close = difflib.get_close_matches(key, list(_FIELDS), n=1)
            hint = f" (did you mean {close[0]!r}?)" if close else ""
            raise ConfigError(f"{p}: unknown key {key!r}{hint}")
    return data


def validate(cfg: TrainConfig) -> None:
    def need(cond: bool, msg: str) -> None:
        if not cond:
            raise ConfigError(msg)

    need(bool(cfg.task), "no task given (--task PRESET or task = ... in the config)")
    need(cfg.out.strip() != "", "out must name a directory, got an empty string")
    need(cfg.model in MODELS, f"model must be one of {', '.join(MODELS)}, got {cfg.model!r}")
    need(cfg.es in STRATEGIES, f"es must be one of {', '.join(STRATEGIES)}, got {cfg.es!r}")
    need(
        cfg.backend in BACKENDS,
        f"backend must be one of {', '.join(BACKENDS)}, got {cfg.backend!r}",
    )
    need(
        cfg.address is None or cfg.backend == "ray",
        f"address {cfg.address!r} goes with backend ray (it is ignored by {cfg.backend})",
    )
    need(cfg.gens is None or cfg.gens >= 1, f"gens must be >= 1, got {cfg.gens}")
    need(
        cfg.max_evals is None or cfg.max_evals >= 1, f"max_evals must be >= 1, got {cfg.max_evals}"
    )
    need(cfg.seed >= 0, f"seed must be >= 0, got {cfg.seed}")
    need(
        1 <= cfg.episodes <= MAX_EPISODES,
        f"episodes must be in [1, {MAX_EPISODES}], got {cfg.episodes}",
    )
    need(cfg.pop is None or cfg.pop <= MAX_POP, f"pop must be <= {MAX_POP}, got {cfg.pop}")
    check_workers(
        cfg.workers, remote=cfg.backend == "ray" and cfg.address is not None, error=ConfigError
    )
    need(cfg.checkpoint_every >= 1, f"checkpoint_every must be >= 1, got {cfg.checkpoint_every}")
    if cfg.test_every is not None:
        need(cfg.test_every >= 0, f"test_every must be >= 0 (0: no tests), got {cfg.test_every}")
        need(
            cfg.test_every == 0 or cfg.max_evals is not None,
            "test_every counts evaluations: give the budget as --max-evals "
            "(or --test-every 0: no tests)",
        )
    need(
        1 <= cfg.test_episodes <= MAX_EPISODES,
        f"test_episodes must be in [1, {MAX_EPISODES}], got {cfg.test_episodes}",
    )
    need(
        cfg.max_steps is None or cfg.max_steps >= 1, f"max_steps must be >= 1, got {cfg.max_steps}"
    )
    need(
        cfg.arithmetic in ARITHMETICS,
        f"arithmetic must be one of {', '.join(ARITHMETICS)}, got {cfg.arithmetic!r}",
    )
    allowed = FIXED_ACTIVATION_DTYPES if cfg.arithmetic == "fixed" else ACTIVATION_DTYPES
    need(
        cfg.activation_dtype is None or cfg.activation_dtype in allowed,
        f"activation_dtype with {cfg.arithmetic} arithmetic must be one of "
        f"{', '.join(allowed)}, got {cfg.activation_dtype!r}",
    )
    if cfg.model == "wnchl":
        need(cfg.mw is not None, "model wnchl needs --mw M (window length >= 1)")
        check_mw(cfg.mw, error=ConfigError)
        need(
            cfg.w0 == "zeros",
            f"w0 only applies to hl and nchl: wnchl has no weights, got {cfg.w0!r}",
        )
    else:
        need(cfg.mw is None, f"mw only applies to model wnchl, not {cfg.model}")


# --- tiny TOML writer (flat keys + one table) --------------------------------------


_BARE_KEY = re.compile(r"[A-Za-z0-9_-]+\Z")


def _toml_str(s: str) -> str:
    """A TOML basic string (JSON's escapes differ: it keeps DEL, escapes as surrogates)."""
    out = []
    for ch in s:
        if ch in '"\\':
            out.append("\\" + ch)
        elif ord(ch) < 0x20 or ord(ch) == 0x7F:
            out.append(f"\\u{ord(ch):04x}")
        else:
            out.append(ch)
    return '"' + "".join(out) + '"'


def _toml_key(k: str) -> str:
    return k if _BARE_KEY.match(k) else _toml_str(k)


def _toml_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        return (
            repr(v)
            if math.isfinite(v)
            else ("nan" if math.isnan(v) else ("inf" if v > 0 else "-inf"))
        )
    if isinstance(v, str):
        return _toml_str(v)
    if isinstance(v, list | tuple):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{_toml_key(k)} = {_toml_value(x)}" for k, x in v.items()) + "}"
    raise TypeError(f"cannot write {type(v).__name__} to TOML")


def to_toml(data: dict[str, Any]) -> str:
    """Flat keys first, then one ``[table]`` per dict value; None values are omitted."""
    lines = [
        f"{_toml_key(k)} = {_toml_value(v)}"
        for k, v in data.items()
        if v is not None and not isinstance(v, dict)
    ]
    for k, v in data.items():
        if isinstance(v, dict):
            lines += ["", f"[{_toml_key(k)}]"] + [
                f"{_toml_key(kk)} = {_toml_value(vv)}" for kk, vv in v.items() if vv is not None
            ]
    return "\n".join(lines) + "\n"


# --- files ---------------------------------------------------------------------------


def encode_checkpoint(cfg: TrainConfig, state: Any, book: dict[str, Any]) -> bytes:
    """The checkpoint file's bytes (npz + JSON, :mod:`wnchl.checkpoint`)."""
    return encode(cfg.to_dict(), state, book)


# --- the run -------------------------------------------------------------------------


@dataclass
class TrainResult:
    run_dir: Path
    generations: int  # completed generations
    best_fitness: float
    best_generation: int
    interrupted: bool = False


class _Progress:
    """tqdm on a terminal; otherwise a plain line every 5 % of the run.

    The run's length is counted in generations, or in evaluations under a
    ``max_evals`` budget.
    """

    def __init__(self, mode: str, gens: int | None, max_evals: int | None, book: dict) -> None:
        tty = sys.stdout.isatty()
        self.mode = mode if mode != "auto" else ("bar" if tty else "lines")
        self.by_evals = max_evals is not None
        self.total = max_evals if self.by_evals else gens
        self.done = book["evaluations"] if self.by_evals else None
        self.every = max(1, (self.total or 20) // 20)
        self.bar = None
        if self.mode == "bar":
            from tqdm import tqdm

            unit = "eval" if self.by_evals else "gen"
            self.bar = tqdm(total=self.total, unit=unit, dynamic_ncols=True)

    def update(self, rec: dict[str, Any]) -> None:
        pos = rec["evaluations"] if self.by_evals else rec["gen"] + 1
        before = self.done if self.done is not None else pos - 1
        self.done = pos
        if self.bar is not None:
            self.bar.set_postfix(best=f"{rec['best_so_far']:.4g}", mean=f"{rec['mean']:.4g}")
            self.bar.n = pos
            self.bar.refresh()
        elif self.mode == "lines" and (
            pos // self.every > before // self.every or pos == self.total or before == 0
        ):
            where = (
                f"evals {pos}/{self.total}  gen {rec['gen']}"
                if self.by_evals
                else f"gen {rec['gen']:4d}/{self.total}"
            )
            print(
                f"{where}  best {rec['best']:.4g}  mean {rec['mean']:.4g}  "
                f"best so far {rec['best_so_far']:.4g}  ({rec['wall_time']:.1f} s)",
                flush=True,
            )

    def note(self, msg: str) -> None:
        """A line of results between the progress updates (on stdout, below a bar)."""
        if self.bar is not None:
            self.bar.write(msg)
        elif self.mode != "off":
            print(msg, flush=True)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


class _Tests:
    """The held-out tests of a run with ``test_every`` (:mod:`wnchl.heldout`). Before a
    generation that would pass a mark, the solution of the state reached is scored at
    that mark: the state a run trained straight to the mark would stop in, so the
    study's mark-by-mark runs and these get the same scores."""

    def __init__(self, setup: _Setup, run: RunDir, book: dict[str, Any]) -> None:
        cfg = setup.cfg
        assert cfg.test_every and cfg.max_evals is not None  # validate()
        self.setup, self.run = setup, run
        self.every, self.budget = cfg.test_every, cfg.max_evals
        self.test = heldout.HeldOut(cfg.test_episodes, cfg.max_steps)
        # Built now, so that a test that cannot run fails before hours of training.
        self.held = heldout.heldout_task(cfg.task, dict(cfg.task_kwargs), self.test)
        self.scores = heldout.read_scores(run.path)
        self.cursor = done = int(book["evaluations"])  # marks below it were passed
        below = sum(1 for m in self.scores if m < done and m % self.every == 0)
        if done > 0 and (done - 1) // self.every > below:
            print(
                f"note: {(done - 1) // self.every - below} test mark(s) below {done} "
                "evaluations were passed before this run was tested; they stay untested",
                file=sys.stderr,
            )

    def _pending(self) -> int | None:
        m = heldout.next_mark(self.every, self.budget, self.cursor)
        while m is not None and m in self.scores:
            m = heldout.next_mark(self.every, self.budget, m + 1)
        return m

    def before(
        self, evaluations: int, committed: tuple[Any, dict], say: Callable, log: Callable
    ) -> None:
        """Score every mark below ``evaluations`` (where the next generation would end);
        ``say`` shows each result, ``log`` gives it to the trackers."""
        state, book = committed
        mark = self._pending()
        while mark is not None and evaluations > mark:
            self.cursor = mark + 1
            genome, kind = heldout.solution(self.setup.strategy, state, book)
            if genome is None:
                mark = self._pending()
                continue
            cfg = self.setup.cfg
            rec, tested = heldout.score_mark(
                cfg,
                genome,
                kind,
                mark=mark,
                generation=int(state.generation),
                book=book,
                test=self.test,
                # Local processes, whatever the training backend (a Ray cluster's
                # workers are elsewhere).
                workers=1 if cfg.backend == "serial" else min(cfg.workers, cores()),
                held=self.held,
            )
            best = heldout.record_mark(self.run.path, self.scores, rec, tested)
            # At the step of the generation the solution is ready for (the next record's).
            log({"gen": int(state.generation), "test_mean": rec["mean"], "test_std": rec["std"]})
            say(
                f"test at {mark} evaluations: {rec['mean']:.1f} ± {rec['std']:.1f} over "
                f"{rec['episodes']} held-out episodes ({kind}"
                f"{', best so far' if best else ''}, {rec['test_time']:.1f} s)"
            )
            mark = self._pending()


def _check_test_episodes(run_dir: Path, cfg: TrainConfig) -> None:
    """One run's marks are tested on the same episodes, or their means would not compare
    (best_tested.policy, the curves)."""
    if not cfg.test_every:
        return
    had = sorted({int(r["episodes"]) for r in heldout.read_scores(run_dir).values()})
    if had and had != [cfg.test_episodes]:
        raise ConfigError(
            f"{run_dir}: its marks were tested on {', '.join(map(str, had))} episodes; "
            f"resume with --test-episodes {had[-1]} (not {cfg.test_episodes})"
        )


def _resolve(cfg: TrainConfig, strategy: Any) -> dict[str, Any]:
    """The config with the strategy's defaults filled in (what the run really used)."""
    d = cfg.to_dict()
    d["pop"] = int(strategy.popsize)
    d["gens"] = cfg.gen_limit()
    for key in STRATEGY_KEYS[1:]:
        if getattr(strategy, key, None) is not None:
            d[key] = getattr(strategy, key)
    return d


# Keys a later version added, with the value a run that began before them has (its
# config file lacks them): a resume does not call the file edited for their absence.
# (ES1 took sigma_decay / sigma_min on 2026-12-25; ES2 and OpenAI-ES always wrote them.)
_ADDED_LATER: dict[str, Any] = {"recommend": "elite", "sigma_decay": 1.0, "sigma_min": 0.0}


def _edited_config(run_dir: Path, resolved: dict[str, Any]) -> str | None:
    """A one-line note when the run's config.toml no longer says what the checkpoint
    does (edited by hand): the resume follows the checkpoint and rewrites the file."""
    path = run_dir / CONFIG_TOML
    try:
        saved = tomllib.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        return None
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError):
        return f"note: {path} is not valid TOML; the resume follows the checkpoint and rewrites it"
    ignore = set(EXECUTION_KEYS) | set(LIMIT_KEYS)
    keys = sorted(k for k in set(saved) | set(resolved) if k not in ignore)

    def same(k: str) -> bool:
        if k not in saved and k in _ADDED_LATER:  # absent: the run began before the key
            return resolved.get(k) in (None, _ADDED_LATER[k])
        return saved.get(k) == resolved.get(k)

    diff = [k for k in keys if not same(k)]
    if not diff:
        return None
    shown = ", ".join(f"{k} = {saved.get(k)!r} there, {resolved.get(k)!r} here" for k in diff[:3])
    return (
        f"note: {path} was edited ({shown}{', ...' if len(diff) > 3 else ''}); a resume "
        "continues the run as it began and rewrites the file (a changed setting is a new "
        "run: --init-policy RUN starts one from its best)"
    )


def _write_config(run: RunDir, resolved: dict[str, Any]) -> None:
    run.write_config(json.dumps(resolved, indent=2) + "\n", to_toml(resolved))


def _load_plugins(plugins: list[str]) -> None:
    """Import the user's modules (they register tasks); a failure is one line naming it."""
    for mod in plugins:
        try:
            importlib.import_module(mod)
        except ImportError as exc:
            raise ConfigError(f"plugin {mod!r} cannot be imported: {exc}") from None
        except Exception as exc:  # noqa: BLE001 - the user's module failed while importing
            raise ConfigError(
                f"plugin {mod!r} failed to import: {type(exc).__name__}: {exc}"
            ) from None


@dataclass
class _Setup:
    """What a run needs before it touches the disk (so bad settings fail first)."""

    cfg: TrainConfig
    spec: EvalSpec
    pkw: dict[str, Any]
    dim: int
    strategy: Any


def _setup(cfg: TrainConfig) -> _Setup:
    import wnchl

    validate(cfg)
    check_installed(cfg.trackers())
    _load_plugins(cfg.plugins)
    spec = cfg.eval_spec()
    task = spec.make_task()
    pkw = spec.policy_kwargs(task)
    dim = wnchl.genome_size(cfg.model, tuple(task.sizes), pkw["eta"] is not None)
    wnchl.policy_from_genome(np.zeros(dim), **pkw)  # fail here, not in a worker, on bad settings
    strategy = make_strategy(cfg.es, dim=dim, **cfg.strategy_params())
    first = strategy.popsize * cfg.episodes  # the first generation's evaluations
    if cfg.max_evals is not None and cfg.max_evals < first:
        raise ConfigError(
            f"max_evals {cfg.max_evals} is less than one generation ({strategy.popsize} "
            f"genomes x {cfg.episodes} episode(s) = {first} evaluations): nothing would train"
        )
    if cfg.test_every and cfg.test_every < first:
        raise ConfigError(
            f"test_every {cfg.test_every} is less than one generation ({first} evaluations): "
            "marks closer than that would score the same solution again (--test-every 0: "
            "no tests)"
        )
    return _Setup(cfg, spec, pkw, dim, strategy)


def first_generation_cost(cfg: TrainConfig) -> int:
    """Evaluations of a run's first generation (population x episodes): no budget below
    it trains anything (:func:`_setup` refuses one)."""
    setup = _setup(dataclasses.replace(cfg, max_evals=None, test_every=None))
    return int(setup.strategy.popsize) * cfg.episodes


def start_genome(setup: _Setup, run_dir: Path | None = None) -> tuple[np.ndarray, Policy] | None:
    """The genome ``init_policy`` names (a policy file, a run directory's best.policy, or
    zoo:NAME), for this run's model, net and η, and its policy: the warm start's point.
    None without one. ``run_dir``: a run that began already kept its copy (start.policy).

    NcHL and WNcHL share a rule table, so either starts the other (the paper's conversion,
    then training); HL's table is per synapse. Read once, when the run starts: the run
    keeps a copy and the start is part of the strategy's state from generation 0, so a
    resume never reads the file again."""
    import wnchl
    from wnchl.zoo import policy_file

    cfg = setup.cfg
    if cfg.init_policy is None:
        return None
    if setup.strategy.START_FIELD is None:
        raise ConfigError(f"{cfg.es} has no start point to set (no --init-policy)")
    kept = None if run_dir is None else Path(run_dir) / START
    source = kept if kept is not None and kept.exists() else policy_file(cfg.init_policy)
    policy = wnchl.load_policy(source)  # missing / bad: PolicyFileError
    where = f"init_policy {cfg.init_policy}"
    if (policy.model == "hl") != (cfg.model == "hl"):
        raise ConfigError(
            f"{where}: a {policy.model} policy cannot start a {cfg.model} run (their rule "
            "tables differ)"
        )
    sizes, eta = setup.pkw["sizes"], setup.pkw["eta"]
    if tuple(policy.sizes) != tuple(sizes):
        raise ConfigError(f"{where}: its net {policy.sizes} is not the task's {tuple(sizes)}")
    if policy.eta != eta:

        def says(e: float | None) -> str:
            return "evolved" if e is None else f"fixed at {e:g}"

        raise ConfigError(f"{where}: its η is {says(policy.eta)}, this run's is {says(eta)}")
    for key in ("input_activation", "w0"):
        if getattr(policy, key) != setup.pkw[key]:
            print(
                f"note: {where} was trained with {key} = {getattr(policy, key)}; this run "
                f"uses {setup.pkw[key]}, so the start behaves differently here",
                file=sys.stderr,
            )
    return table_to_genome(cfg.model, sizes, policy.rules, eta is not None), policy


def _new_book() -> dict[str, Any]:
    return {
        "best_genome": None,
        "best_fitness": -math.inf,
        "best_generation": -1,
        "evaluations": 0,
        "env_steps": 0,
        "wall_time": 0.0,
    }


def train(
    cfg: TrainConfig,
    *,
    progress: str = "auto",
    callback: Callable[[dict[str, Any]], None] | None = None,
) -> TrainResult:
    """Start a training run in ``cfg.out`` (see the module doc and :mod:`wnchl.rundir`).

    Args:
        cfg: a validated config (:func:`make_config`).
        progress: ``"auto"`` (tqdm on a terminal, plain lines otherwise), ``"bar"``,
            ``"lines"`` or ``"off"``.
        callback: called with each generation's log record after it is logged
            (a KeyboardInterrupt raised there stops the run like Ctrl-C).
    """
    setup = _setup(cfg)
    start = start_genome(setup)  # a bad --init-policy fails before the run directory exists
    with RunDir.create(cfg.out) as run:
        if run.restarted:
            print(
                f"note: {run.path} was stopped before its first checkpoint; starting it again",
                file=sys.stderr,
            )
        return _start(setup, run, progress, callback, start)


def _start(
    setup: _Setup,
    run: RunDir,
    progress: str,
    callback: Any,
    start: tuple[np.ndarray, Policy] | None,
) -> TrainResult:
    cfg = setup.cfg
    state = setup.strategy.init(cfg.seed, setup.dim)
    if start is not None:
        state = setup.strategy.start_at(state, start[0])
    book = _new_book()
    _write_config(run, _resolve(cfg, setup.strategy))
    if start is not None:
        run.write_start(start[1])
    run.write_checkpoint(encode_checkpoint(cfg, state, book))
    run.start_log(0)
    return _loop(setup, run, state, book, progress, callback)


def resume(
    run_dir: str | os.PathLike,
    *,
    overrides: dict[str, Any] | None = None,
    progress: str = "auto",
    callback: Callable[[dict[str, Any]], None] | None = None,
) -> TrainResult:
    """Continue a run from its checkpoint (a run stopped before its first checkpoint starts
    from its config). ``overrides`` may change execution keys (workers, backend, address,
    progress, checkpoint_every) and the limits ``gens`` / ``max_evals`` (to extend a run).
    An old pickle checkpoint (``checkpoint.pkl``) is refused (:mod:`wnchl.checkpoint`)."""
    with RunDir.open(run_dir) as run:
        ck: Checkpoint | None = read_checkpoint(run.path) if run.has_checkpoint() else None
        source = run.path / (CHECKPOINT if ck is not None else CONFIG_JSON)
        values = dict(ck.config) if ck is not None else run.saved_config() or {}
        done = int(ck.state.generation) if ck is not None else 0
        run.check_log(done)  # a damaged log stops the resume before anything is written
        for k, v in (overrides or {}).items():
            if k == "out" and Path(v).resolve() != run.path.resolve():
                raise ConfigError(f"--resume continues in {run_dir}; drop --out {v}")
            if k not in EXECUTION_KEYS and k not in LIMIT_KEYS and v != values.get(k):
                raise ConfigError(
                    f"cannot change {k!r} when resuming (it would change the results)"
                )
            values[k] = v
        if values.get("model") == "wnchl" and values.get("w0", "zeros") != "zeros":
            # Recorded before wnchl refused it: the value never had an effect.
            print(f"note: w0 = {values['w0']!r} ignored (wnchl has no weights)", file=sys.stderr)
            values["w0"] = "zeros"
        if values.get("backend") != "ray" and "address" not in (overrides or {}):
            values["address"] = None  # a Ray run resumed here with another backend
        gens = values.get("gens")
        if isinstance(gens, int) and not isinstance(gens, bool) and gens < done:
            raise ConfigError(
                f"{run_dir} has completed {done} generations; --gens {gens} would undo "
                f"them (nothing is changed): pass --gens N >= {done} to extend the run"
            )
        max_evals = values.get("max_evals")
        spent = int(ck.book["evaluations"]) if ck is not None else 0
        if isinstance(max_evals, int) and not isinstance(max_evals, bool) and max_evals < spent:
            raise ConfigError(
                f"{run_dir} has spent {spent} evaluations; --max-evals {max_evals} would undo "
                f"them (nothing is changed): pass --max-evals N >= {spent} to extend the run"
            )
        values["out"] = str(run_dir)
        setup = _setup(make_config(values, source=str(source)))
        _check_test_episodes(run.path, setup.cfg)
        if ck is None:
            return _start(setup, run, progress, callback, start_genome(setup, run.path))
        state, book = ck.state, dict(ck.book)
        changed = provenance.arithmetic_change(
            provenance.first_arithmetic(run.path),
            provenance.arithmetic(),
            setup.cfg.model,
            mw=setup.cfg.mw,
            sizes=tuple(setup.pkw["sizes"]),
            fixed=setup.cfg.arithmetic == "fixed",
        )
        if changed:
            print(changed, file=sys.stderr)
        resolved = _resolve(setup.cfg, setup.strategy)
        edited = _edited_config(run.path, resolved)
        if edited:
            print(edited, file=sys.stderr)
        _write_config(run, resolved)  # gens may have been extended
        _sync_best(run, book, setup)
        _sync_recommended(run, state, book, setup)
        run.start_log(state.generation)
        return _loop(setup, run, state, book, progress, callback)


def _loop(
    setup: _Setup, run: RunDir, state: Any, book: dict[str, Any], progress: str, callback: Any
) -> TrainResult:
    """Generations from ``state`` to the limit or budget: evaluate, log, checkpoint."""
    cfg, strategy = setup.cfg, setup.strategy
    # States are values (never mutated), so the last committed one is simply kept and
    # encoded when it is written.
    committed = written = (state, book)
    limit = cfg.gen_limit()
    bar = _Progress(progress, limit, cfg.max_evals, book)
    tests = _Tests(setup, run, book) if cfg.test_every else None  # 0: none
    # Trackers first: one that cannot start (W&B without a login) must not leave the
    # workers (or a local Ray) running.
    try:
        trackers = Trackers(cfg.trackers(), run.path, cfg.to_dict())
    except BaseException:
        bar.close()
        raise
    try:
        backend = make_backend(cfg.backend, setup.spec, cfg.workers, cfg.address)
    except BaseException:
        trackers.close()
        bar.close()
        raise
    interrupted = False
    shown: np.ndarray | None = None  # the recommended solution last written
    try:
        while limit is None or state.generation < limit:
            gen = state.generation
            t0 = time.perf_counter()
            pop, state = strategy.ask(state)
            # An evaluation is one episode: a genome scored on K episodes costs K.
            cost = len(pop) * cfg.episodes
            if tests is not None:
                tests.before(book["evaluations"] + cost, committed, bar.note, trackers.log)
            if cfg.max_evals is not None and book["evaluations"] + cost > cfg.max_evals:
                break  # the budget is spent: a generation never exceeds it
            fitness, steps, evals = evaluate_population(
                backend,
                pop,
                seed=cfg.seed,
                generation=gen,
                episodes=cfg.episodes,
                retry=cfg.retry,
            )
            new_state, metrics = strategy.tell(state, pop, fitness)
            book = dict(book)
            i = int(np.argmax(fitness))
            if fitness[i] > book["best_fitness"]:
                book.update(
                    best_genome=pop[i].copy(),
                    best_fitness=float(fitness[i]),
                    best_generation=gen,
                )
                run.write_best(_best_policy(book, setup))
            dt = time.perf_counter() - t0
            book["evaluations"] += evals * cfg.episodes  # retries included
            book["env_steps"] += steps
            book["wall_time"] += dt
            rec = {
                "gen": gen,
                "best": float(fitness.max()),
                "mean": float(fitness.mean()),
                "std": float(fitness.std()),
                "min": float(fitness.min()),
                "best_so_far": book["best_fitness"],
                **{k: float(v) for k, v in metrics.items()},
                "evaluations": book["evaluations"],
                "env_steps": book["env_steps"],
                "gen_time": dt,
                "wall_time": book["wall_time"],
            }
            run.append_log(rec)
            trackers.log(rec)
            state = new_state
            committed = (state, book)
            if state.generation % cfg.checkpoint_every == 0:
                run.write_checkpoint(encode_checkpoint(cfg, *committed))
                shown = _write_recommended(run, *committed, setup, unless=shown)
                written = committed
            bar.update(rec)
            if callback is not None:
                callback(rec)
        if tests is not None:  # a --gens stop: the marks it reached exactly
            tests.before(committed[1]["evaluations"] + 1, committed, bar.note, trackers.log)
        if committed is not written:  # the last generation, or a stop on the budget
            run.write_checkpoint(encode_checkpoint(cfg, *committed))
        _write_recommended(run, *committed, setup)  # at the end, with the final counts
    except KeyboardInterrupt:
        interrupted = True
        run.write_checkpoint(encode_checkpoint(cfg, *committed))
        _sync_best(run, committed[1], setup)  # best.policy may be ahead of the checkpoint
        _write_recommended(run, *committed, setup)
    finally:
        bar.close()
        backend.close()
        trackers.close()
    state, book = committed
    return TrainResult(
        run.path, state.generation, book["best_fitness"], book["best_generation"], interrupted
    )


def _run_meta(cfg: TrainConfig) -> dict[str, Any]:
    """How a run's policies were trained, recorded in each policy file it writes."""
    from wnchl.policy import default_activation_dtype

    return {
        "es": cfg.es,
        "episodes": cfg.episodes,
        "train_seed": cfg.seed,
        "task_kwargs": dict(cfg.task_kwargs),
        # how the evolved controller computed: eval / export / verify default to it
        "arithmetic": cfg.arithmetic,
        "activation_dtype": default_activation_dtype(cfg.arithmetic, cfg.activation_dtype),
    }


def _best_policy(book: dict[str, Any], setup: _Setup) -> Policy:
    import wnchl

    pol = wnchl.policy_from_genome(book["best_genome"], **setup.pkw)
    meta = {
        "fitness": book["best_fitness"],
        "generation": book["best_generation"],
        **_run_meta(setup.cfg),
    }
    return dataclasses.replace(pol, meta=meta)


def _recommended_policy(state: Any, book: dict[str, Any], setup: _Setup) -> Policy | None:
    """The strategy's recommended solution in ``state`` as a policy (None: it has none,
    e.g. random search, whose best sample is best.policy)."""
    import wnchl

    x = setup.strategy.recommended(state)
    if x is None:
        return None
    pol = wnchl.policy_from_genome(np.asarray(x), **setup.pkw)
    meta = {
        "solution": setup.strategy.recommended_kind(),
        "generation": int(state.generation),
        "evaluations": int(book["evaluations"]),
        **_run_meta(setup.cfg),
    }
    return dataclasses.replace(pol, meta=meta)


def _write_recommended(
    run: RunDir,
    state: Any,
    book: dict[str, Any],
    setup: _Setup,
    *,
    unless: np.ndarray | None = None,
) -> np.ndarray | None:
    """Write recommended.policy, unless the solution is ``unless`` (already on disk: ES1's
    elite holds for many generations, and each write is an fsync). Returns the solution."""
    x = setup.strategy.recommended(state)
    if x is None or (unless is not None and np.array_equal(x, unless)):
        return unless
    pol = _recommended_policy(state, book, setup)
    assert pol is not None
    run.write_recommended(pol)
    return np.array(x, copy=True)


def _sync_recommended(run: RunDir, state: Any, book: dict[str, Any], setup: _Setup) -> None:
    """Make recommended.policy the checkpoint's (a kill may leave the one before it). A
    file with the checkpoint's solution is kept as it is (a study mark's test scores)."""
    import wnchl

    want = _recommended_policy(state, book, setup)
    if want is None:
        return
    try:
        have = wnchl.load_policy(run.path / RECOMMENDED)
        if np.array_equal(have.rules, want.rules):
            return
    except WnchlError:
        pass
    run.write_recommended(want)


def _sync_best(run: RunDir, book: dict[str, Any], setup: _Setup) -> None:
    """Make best.policy the checkpoint's best (a killed run may have written a later one)."""
    import wnchl

    if book["best_genome"] is None:
        run.drop_best()
        return
    want = _best_policy(book, setup)
    try:
        have = wnchl.load_policy(run.path / BEST)
        if np.array_equal(have.rules, want.rules) and have.meta == want.meta:
            return
    except WnchlError:
        pass
    run.write_best(want)
