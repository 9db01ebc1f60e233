# Two commands set everything up on a fresh machine:
#   make run   - create .venv, install, launch the paper's static fleet (one process per AUV)
#   make test  - create .venv, install with test tools, run the whole suite

PYTHON ?= python3
VENV   ?= .venv
BIN     = $(VENV)/bin
STAMP   = $(VENV)/.installed

.PHONY: run test lint bench reproduce clean

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip
	$(BIN)/pip install --quiet -e '.[dev]'
	touch $(STAMP)

run: $(STAMP)
	$(BIN)/auvhunt launch scenarios/paper_static.toml --out out/paper_static

test: $(STAMP)
	$(BIN)/python -m pytest

lint: $(STAMP)
	$(BIN)/ruff check agents world channel scenarios tests
	$(BIN)/mypy agents world channel scenarios

bench: $(STAMP)
	$(BIN)/python benchmarks/montecarlo.py

reproduce: $(STAMP)
	$(BIN)/auvhunt reproduce --runs 100 --out out/reproduce

clean:
	rm -rf $(VENV) out build *.egg-info
