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
# mypy checks the whole wnchl package; codegen/ and c_runtime/ are checked as packages of
# their own (see pyproject.toml).

# The suite spreads its test files over the cores (pytest-xdist; a file's tests stay in
# one worker, so its module fixtures are built once), one worker per CPU this process may
# use (nproc; xdist's own "auto" counts physical cores when psutil is installed, which is
# 1 on a 2-vCPU machine): `make test TEST_JOBS=0` runs it in one process.
TEST_JOBS ?= $(shell nproc 2>/dev/null || echo 2)

test: lint
	$(BIN)/python -m pytest -q -n $(TEST_JOBS) --dist loadfile

lint: $(STAMP)
	$(BIN)/ruff check $(PYDIRS)
	$(BIN)/ruff format --check $(PYDIRS)
	$(BIN)/mypy wnchl
	$(BIN)/mypy codegen c_runtime

bench: $(STAMP)
	$(BIN)/python -m bench

demo: $(STAMP)
	$(BIN)/python -m wnchl.demo

clean:
	rm -rf $(VENV) build *.egg-info .pytest_cache
