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
import pickle
import re
import sys
import time
import tomllib
from collections.abc import Callable
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

import numpy as np

from wnchl.errors import ConfigError, WnchlError
from wnchl.es import STRATEGIES, make_strategy
from wnchl.evaluate import EvalSpec, evaluate_population
from wnchl.limits import MAX_CONFIG_BYTES, MAX_EPISODES, MAX_INT, MAX_POP, check_mw, check_workers
from wnchl.parallel import BACKENDS, make_backend
from wnchl.rundir import (  # noqa: F401 - the run file names are part of this module's API
    BEST,
    CHECKPOINT,
    CONFIG_JSON,
    CONFIG_TOML,
    LOG,
    RunDir,
    read_log,
)
from wnchl.vocab import ACTIVATION_DTYPES, ARITHMETICS, FIXED_ACTIVATION_DTYPES, MODELS

CHECKPOINT_FORMAT = "wnchl-checkpoint"
CHECKPOINT_VERSION = 1

# Keys that only change how a run is executed, never its results: they may differ on resume.
EXECUTION_KEYS = ("workers", "backend", "address", "out", "progress", "checkpoint_every")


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
    gens: int = 500
    sigma: float | None = None
    lr: float | None = None
    lr_decay: float | None = None
    sigma_decay: float | None = None
    lr_min: float | None = None
    sigma_min: float | None = None
    parents: int | None = None
    init_range: float | None = None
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

    def strategy_params(self) -> dict[str, Any]:
        return dict(
            popsize=self.pop,
            sigma=self.sigma,
            lr=self.lr,
            lr_decay=self.lr_decay,
            sigma_decay=self.sigma_decay,
            lr_min=self.lr_min,
            sigma_min=self.sigma_min,
            parents=self.parents,
            init_range=self.init_range,
        )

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
    for key in data:  # check now so the message names the file
        if key not in _FIELDS:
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
    need(cfg.gens >= 1, f"gens must be >= 1, got {cfg.gens}")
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


def load_checkpoint(run_dir: str | os.PathLike) -> dict[str, Any]:
    path = Path(run_dir) / CHECKPOINT
    if not path.exists():
        raise WnchlError(f"{run_dir}: no {CHECKPOINT} to resume from")
    try:
        with open(path, "rb") as fh:
            ck = pickle.load(fh)
    except Exception as exc:  # noqa: BLE001 - any unpickling failure is a bad file
        raise WnchlError(f"{path}: unreadable checkpoint ({type(exc).__name__})") from None
    if not isinstance(ck, dict) or ck.get("format") != CHECKPOINT_FORMAT:
        raise WnchlError(f"{path}: not a wnchl checkpoint")
    if ck.get("version", 0) > CHECKPOINT_VERSION:
        raise WnchlError(f"{path}: checkpoint version {ck['version']} is too new; upgrade wnchl")
    return ck


def encode_checkpoint(cfg: TrainConfig, state: Any, book: dict[str, Any]) -> bytes:
    # Serialised at commit time: cma's ask mutates its object, so a later pickle of
    # the same state would not be the committed one.
    ck = {
        "format": CHECKPOINT_FORMAT,
        "version": CHECKPOINT_VERSION,
        "config": cfg.to_dict(),
        "state": state,
        "book": book,
    }
    return pickle.dumps(ck, protocol=pickle.HIGHEST_PROTOCOL)


# --- the run -------------------------------------------------------------------------


@dataclass
class TrainResult:
    run_dir: Path
    generations: int  # completed generations
    best_fitness: float
    best_generation: int
    interrupted: bool = False


class _Progress:
    """tqdm on a terminal; otherwise a plain line every ``every`` generations."""

    def __init__(self, mode: str, total: int, initial: int) -> None:
        tty = sys.stdout.isatty()
        self.mode = mode if mode != "auto" else ("bar" if tty else "lines")
        self.every = max(1, total // 20)
        self.bar = None
        if self.mode == "bar":
            from tqdm import tqdm

            self.bar = tqdm(total=total, initial=initial, unit="gen", dynamic_ncols=True)

    def update(self, rec: dict[str, Any], total: int) -> None:
        if self.bar is not None:
            self.bar.set_postfix(best=f"{rec['best_so_far']:.4g}", mean=f"{rec['mean']:.4g}")
            self.bar.update(1)
        elif self.mode == "lines" and (rec["gen"] % self.every == 0 or rec["gen"] == total - 1):
            print(
                f"gen {rec['gen']:4d}/{total}  best {rec['best']:.4g}  mean {rec['mean']:.4g}  "
                f"best so far {rec['best_so_far']:.4g}  ({rec['wall_time']:.1f} s)",
                flush=True,
            )

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


def _resolve(cfg: TrainConfig, strategy: Any) -> dict[str, Any]:
    """The config with the strategy's defaults filled in (what the run really used)."""
    d = cfg.to_dict()
    d["pop"] = int(strategy.popsize)
    for key in (
        "sigma",
        "lr",
        "lr_decay",
        "sigma_decay",
        "lr_min",
        "sigma_min",
        "parents",
        "init_range",
    ):
        if hasattr(strategy, key) and getattr(strategy, key) is not None:
            d[key] = getattr(strategy, key)
    return d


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
    _load_plugins(cfg.plugins)
    spec = cfg.eval_spec()
    task = spec.make_task()
    pkw = spec.policy_kwargs(task)
    dim = wnchl.genome_size(cfg.model, tuple(task.sizes), pkw["eta"] is not None)
    wnchl.policy_from_genome(np.zeros(dim), **pkw)  # fail here, not in a worker, on bad settings
    strategy = make_strategy(cfg.es, **cfg.strategy_params())
    return _Setup(cfg, spec, pkw, dim, strategy)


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
    with RunDir.create(cfg.out) as run:
        if run.restarted:
            print(
                f"note: {run.path} was stopped before its first checkpoint; starting it again",
                file=sys.stderr,
            )
        return _start(setup, run, progress, callback)


def _start(setup: _Setup, run: RunDir, progress: str, callback: Any) -> TrainResult:
    cfg = setup.cfg
    state = setup.strategy.init(cfg.seed, setup.dim)
    book = _new_book()
    _write_config(run, _resolve(cfg, setup.strategy))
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
    progress, checkpoint_every) and raise ``gens`` (to extend a run)."""
    with RunDir.open(run_dir) as run:
        ck = load_checkpoint(run.path) if run.has_checkpoint() else None
        source = run.path / (CHECKPOINT if ck is not None else CONFIG_JSON)
        values = dict(ck["config"]) if ck is not None else run.saved_config() or {}
        done = int(ck["state"].generation) if ck is not None else 0
        run.check_log(done)  # a damaged log stops the resume before anything is written
        for k, v in (overrides or {}).items():
            if k == "out" and Path(v).resolve() != run.path.resolve():
                raise ConfigError(f"--resume continues in {run_dir}; drop --out {v}")
            if k not in EXECUTION_KEYS and k != "gens" and v != values.get(k):
                raise ConfigError(
                    f"cannot change {k!r} when resuming (it would change the results)"
                )
            values[k] = v
        gens = values.get("gens")
        if isinstance(gens, int) and not isinstance(gens, bool) and gens < done:
            raise ConfigError(
                f"{run_dir} has completed {done} generations; --gens {gens} would undo "
                f"them (nothing is changed): pass --gens N >= {done} to extend the run"
            )
        values["out"] = str(run_dir)
        setup = _setup(make_config(values, source=str(source)))
        if ck is None:
            return _start(setup, run, progress, callback)
        state, book = ck["state"], dict(ck["book"])
        if hasattr(state, "es"):  # cma picks its popsize at init
            setup.strategy.popsize = int(state.es.popsize)
        _write_config(run, _resolve(setup.cfg, setup.strategy))  # gens may have been extended
        _sync_best(run, book, setup)
        run.start_log(state.generation)
        return _loop(setup, run, state, book, progress, callback)


def _loop(
    setup: _Setup, run: RunDir, state: Any, book: dict[str, Any], progress: str, callback: Any
) -> TrainResult:
    """Generations from ``state`` to ``cfg.gens``: evaluate, log, checkpoint."""
    cfg, strategy = setup.cfg, setup.strategy
    committed = (encode_checkpoint(cfg, state, book), state.generation, book)
    bar = _Progress(progress, cfg.gens, state.generation)
    backend = make_backend(cfg.backend, setup.spec, cfg.workers, cfg.address)
    interrupted = False
    try:
        while state.generation < cfg.gens:
            gen = state.generation
            t0 = time.perf_counter()
            pop, state = strategy.ask(state)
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
            book["evaluations"] += evals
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
            state = new_state
            committed = (encode_checkpoint(cfg, state, book), state.generation, book)
            if state.generation % cfg.checkpoint_every == 0 or state.generation == cfg.gens:
                run.write_checkpoint(committed[0])
            bar.update(rec, cfg.gens)
            if callback is not None:
                callback(rec)
    except KeyboardInterrupt:
        interrupted = True
        run.write_checkpoint(committed[0])
        _sync_best(run, committed[2], setup)  # best.policy may be ahead of the checkpoint
    finally:
        bar.close()
        backend.close()
    _, generation, book = committed
    return TrainResult(
        run.path, generation, book["best_fitness"], book["best_generation"], interrupted
    )


def _best_policy(book: dict[str, Any], setup: _Setup) -> Any:
    import wnchl
    from wnchl.policy import default_activation_dtype

    cfg = setup.cfg
    pol = wnchl.policy_from_genome(book["best_genome"], **setup.pkw)
    meta = {
        "fitness": book["best_fitness"],
        "generation": book["best_generation"],
        "es": cfg.es,
        "episodes": cfg.episodes,
        "train_seed": cfg.seed,
        "task_kwargs": dict(cfg.task_kwargs),
        # how the evolved controller computed: eval / export / verify default to it
        "arithmetic": cfg.arithmetic,
        "activation_dtype": default_activation_dtype(cfg.arithmetic, cfg.activation_dtype),
    }
    return dataclasses.replace(pol, meta=meta)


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
