# The README's commands. Everything runs inside .venv, created on first use.
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: test lint bench demo clean

$(STAMP): pyproject.toml
	test -x $(BIN)/pip || $(PY) -m venv --clear $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip
	$(BIN)/python -m pip install -q -e ".[test,gym,plot,ray,tensorboard,wandb]"
	touch $(STAMP)

PYDIRS := wnchl tests bench codegen tools
# Type-checked so far (the C side, the strategies / checkpoints / study; the rest of wnchl
# is being changed in parallel).
# codegen/ and c_runtime/ are checked as packages of their own (see pyproject.toml).
MYPY_WNCHL := wnchl/cbridge.py wnchl/export.py wnchl/checks wnchl/targets \
	wnchl/commands/export.py wnchl/commands/verify.py wnchl/demo.py \
	wnchl/progress.py wnchl/commands/flags.py wnchl/tasks/signals.py wnchl/tasks/ant_signals.py \
	wnchl/provenance.py wnchl/trackers.py wnchl/gym_envs.py \
	wnchl/es wnchl/checkpoint.py wnchl/experiments/learning.py wnchl/experiments/marks.py \
	wnchl/zoo wnchl/recipes wnchl/commands/zoo.py

test: lint
	$(BIN)/python -m pytest -q

lint: $(STAMP)
	$(BIN)/ruff check $(PYDIRS)
	$(BIN)/ruff format --check $(PYDIRS)
	$(BIN)/mypy $(MYPY_WNCHL)
	$(BIN)/mypy codegen c_runtime

bench: $(STAMP)
	$(BIN)/python -m bench

demo: $(STAMP)
	$(BIN)/python -m wnchl.demo

clean:
	rm -rf $(VENV) build *.egg-info .pytest_cache
