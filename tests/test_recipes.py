"""Recipes: shipped TOML configs behind `wnchl train --recipe`, overridden by --config and flags."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from wnchl.cli import main
from wnchl.errors import ConfigError
from wnchl.recipes import description, load_recipe, recipe_names
from wnchl.train import PORTFOLIO_KEYS, make_config


def test_every_shipped_recipe_is_a_valid_config_with_a_description() -> None:
    assert "ant-fast" in recipe_names()
    for name in recipe_names():
        keys = {k: v for k, v in load_recipe(name).items() if k not in PORTFOLIO_KEYS}
        cfg = make_config({**keys, "out": "unused"}, source=name)
        assert cfg.task and description(name)
    fast = load_recipe("ant-fast")
    assert fast["task"] == "ant-medium" and fast["model"] == "nchl" and fast["max_evals"] <= 25000
    # It is the learning study's arm whose run it reproduces, setting for setting.
    from wnchl.experiments.learning import ARMS

    assert {k: fast[k] for k in ARMS["es1-reeval-mean"]} == ARMS["es1-reeval-mean"]
    # ant-fast-pair: two ant-fast searches that share 25 000 evaluations with the pick's.
    pair = load_recipe("ant-fast-pair")
    assert (pair["portfolio"], pair["pick_episodes"], pair["max_evals"]) == (2, 10, 25000)
    assert {k: v for k, v in pair.items() if k not in (*PORTFOLIO_KEYS, "max_evals")} == {
        k: v for k, v in fast.items() if k != "max_evals"
    }
    # ant-fast-race: four ant-fast searches to 4 000, the best going on to 12 960.
    from wnchl.portfolio import check_race

    race = load_recipe("ant-fast-race")
    assert (race["portfolio"], race["race_at"], race["pick_episodes"]) == (4, 4000, 10)
    assert race["max_evals"] == 25000 and check_race(25000, 4, 10, 4000) == 4000
    assert {k: v for k, v in race.items() if k not in (*PORTFOLIO_KEYS, "max_evals")} == {
        k: v for k, v in fast.items() if k != "max_evals"
    }


def test_recipe_list_and_unknown_recipe(capsys) -> None:
    assert main(["train", "--recipe", "list"]) == 0
    out = capsys.readouterr().out
    assert out.startswith("ant-fast: ") and out.count("\n") == len(recipe_names())
    assert main(["train", "--recipe", "no-such"]) == 2
    err = capsys.readouterr().err
    assert "unknown recipe 'no-such' (known: ant-fast" in err and err.count("\n") == 1


def test_config_file_and_flags_override_a_recipe(tmp_path: Path) -> None:
    cfg = tmp_path / "c.toml"
    cfg.write_text("sigma = 0.3\nparents = 2\npop = 6\n")
    run = tmp_path / "run"
    args = ["train", "--recipe", "ant-fast", "--config", str(cfg), "--pop", "4"]
    args += ["--max-evals", "8", "--max-steps", "10", "--out", str(run), "--progress", "off"]
    assert main([*args, "--workers", "1", "--backend", "serial"]) == 0
    resolved = json.loads((run / "config.json").read_text())
    recipe = load_recipe("ant-fast")
    assert resolved["es"] == recipe["es"] and resolved["task"] == "ant-medium"  # the recipe
    assert resolved["sigma"] == 0.3  # the config file over the recipe
    assert resolved["pop"] == 4 and resolved["max_evals"] == 8  # flags over both
    with pytest.raises(SystemExit):
        main(["train", "--recipe"])
    assert main(["train", "--resume", str(run), "--recipe", "ant-fast"]) == 2


def test_a_recipe_key_is_checked_like_a_config_key(tmp_path: Path, monkeypatch) -> None:
    import wnchl.recipes as recipes

    (tmp_path / "bad.toml").write_text("# bad\ntask = 'ant-medium'\npopsize = 3\n")
    monkeypatch.setattr(recipes, "_dir", lambda: tmp_path)
    with pytest.raises(ConfigError, match="unknown key 'popsize'"):
        load_recipe("bad")
