# Two commands do all the set-up themselves on a fresh machine: `make train` and `make test`.
# Both create .venv when it is missing: torch (CPU build, pinned by constraints.txt) first, then `-e .[dev]`.
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
PIP := $(PY) -m pip
PIP_FLAGS := --disable-pip-version-check -q -c constraints.txt
PYTEST_ARGS ?=
NAME ?= components
ARGS ?=

.PHONY: train test test-all lint bench sweep clean-venv

$(VENV)/.installed: pyproject.toml constraints.txt
	@test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PIP) install $(PIP_FLAGS) torch==2.13.0
	$(PIP) install $(PIP_FLAGS) -e ".[dev]"
	@touch $@

train: $(VENV)/.installed
	$(PY) -m dynfly.train +experiment=base_dyn $(ARGS)

test: $(VENV)/.installed
	$(PY) -m pytest -m "not slow" $(PYTEST_ARGS)

test-all: $(VENV)/.installed
	$(PY) -m pytest $(PYTEST_ARGS)

lint: $(VENV)/.installed
	$(VENV)/bin/ruff check .
	$(VENV)/bin/ruff format --check .

bench: $(VENV)/.installed
	$(PY) -m dynfly.bench $(ARGS)

sweep: $(VENV)/.installed
	$(PY) -m dynfly.train -cd sweeps -cn $(NAME) $(ARGS)

clean-venv:
	rm -rf $(VENV)
