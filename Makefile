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

.PHONY: train test test-all lint bench sweep gpu-check clean-venv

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

# On a machine with a CUDA card: the tests that need one, the bench's CUDA rows, and a bf16-mixed training run
# evaluated with the sampler replayed as a CUDA graph; everything lands in gpu-check/.
gpu-check: $(VENV)/.installed
	$(PY) -c "import torch, sys; sys.exit(0 if torch.cuda.is_available() else 'gpu-check: no CUDA device')"
	$(PY) -m pytest -q -k cuda tests
	$(PY) -m dynfly.bench --only hardware,sampling,memory --json gpu-check/bench.json
	$(PY) -m dynfly.train +experiment=base_dyn debug=fast trainer=gpu hydra.run.dir=gpu-check/train
	$(PY) -m dynfly.evaluate ckpt_path=gpu-check/train/checkpoints/last.ckpt inference.cuda_graph=true \
		eval.max_episodes=8 hydra.run.dir=gpu-check/eval

clean-venv:
	rm -rf $(VENV)
