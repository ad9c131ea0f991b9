# Two entry points, each bootstrapping .venv from nothing.
PY ?= python3.11
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: demo test lint bench clean

$(STAMP): pyproject.toml constraints.txt
	@command -v $(PY) >/dev/null || { echo "need $(PY) on PATH (or: make PY=python3 ...)"; exit 1; }
	$(PY) -m venv $(VENV)
	$(BIN)/pip install -q --upgrade pip
	$(BIN)/pip install -q -c constraints.txt -e '.[all,dev]'
	# the conformance oracle: stable-worldmodel's env code, without its heavy requirements
	$(BIN)/pip install -q --no-deps stable-worldmodel==0.1.1
	touch $(STAMP)

demo: $(STAMP)
	$(BIN)/qantara demo

test: $(STAMP)
	$(BIN)/ruff check src tests benchmarks
	$(BIN)/ruff format --check src tests benchmarks
	$(BIN)/pytest

lint: $(STAMP)
	$(BIN)/ruff format src tests benchmarks
	$(BIN)/ruff check --fix src tests benchmarks

bench: $(STAMP)
	$(BIN)/python benchmarks/speed/train_throughput.py
	$(BIN)/python benchmarks/speed/planning.py

clean:
	rm -rf $(VENV) runs .pytest_cache .ruff_cache
