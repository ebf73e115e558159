"""Training recipes: `wnchl train` configs shipped with the package (``NAME.toml`` here).

``wnchl train --recipe NAME`` starts from the recipe; ``--config FILE`` and flags
override it (defaults < recipe < config file < flags). A recipe's first comment line
is its one-line description (``wnchl train --recipe list``).
"""

from __future__ import annotations

from importlib import resources
from pathlib import Path
from typing import Any

from wnchl.errors import ConfigError


def _dir() -> Path:
    return Path(str(resources.files(__name__)))


def recipe_names() -> list[str]:
    return sorted(p.stem for p in _dir().glob("*.toml"))


def recipe_path(name: str) -> Path:
    path = _dir() / f"{name}.toml"
    if not path.is_file():
        known = ", ".join(recipe_names()) or "none"
        raise ConfigError(f"unknown recipe {name!r} (known: {known}; `--recipe list` shows them)")
    return path


def description(name: str) -> str:
    """The recipe's first comment line (without ``#``)."""
    for line in recipe_path(name).read_text().splitlines():
        if line.startswith("#"):
            return line.lstrip("#").strip()
    return ""


def load_recipe(name: str) -> dict[str, Any]:
    """The recipe's config keys (checked like a config file's)."""
    from wnchl.train import load_config_file

    return load_config_file(recipe_path(name))
