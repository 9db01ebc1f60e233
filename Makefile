# Two commands set everything up on a fresh machine:
#   make run   - create .venv, install, launch the paper's static fleet (one process per AUV)
#   make test  - create .venv, install with test tools, lint (ruff, mypy, layers), run the default suite
#                (the tests without the wall clock two at a time, then the timing ones alone)
#   make test-fast - the tests that start no process (about a minute), while you work
#   make test-deploy - the deployment tier: hosts as network namespaces, secure mode's attacks
#                (root; CI runs it after make test; make test-all runs both)

PYTHON ?= python3
VENV   ?= .venv
BIN     = $(VENV)/bin
STAMP   = $(VENV)/.installed

LAYERS  = $(VENV)/layers

.PHONY: run test test-fast test-deploy test-all lint lint-imports bench reproduce clean

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip 'setuptools>=70'
	$(BIN)/pip install --quiet -e '.[dev]'
	touch $(STAMP)

run: $(STAMP)
	$(BIN)/auvhunt launch scenarios/paper_static.toml --out out/paper_static

# Two runs: the tests that keep no clock two at a time (pytest-xdist; CPU
# bound, the machine's two cores; the modules that build in a source tree on
# one worker, xdist_group), then those that depend on the wall clock
# (real-time fleets, link cuts, network namespaces) one by one, unloaded.
test: lint
	$(BIN)/python -m pytest -m "not timing and not deploy" -n 2 --dist loadgroup
	$(BIN)/python -m pytest -m "timing and not deploy"

# The deployment tier, one by one: fleets across hosts made as network
# namespaces (link cuts, lost and restarted hosts, a Zenoh router) and secure
# mode against intruders, stolen, revoked and expiring certificates. Wall
# clock for the most part (15 s link cuts, Zenoh's 10 s lease, 20 s attacks).
test-deploy: $(STAMP)
	$(BIN)/python -m pytest -m deploy

test-all: test test-deploy

# No process, no network, no clock: the loop to run while working.
test-fast: $(STAMP)
	$(BIN)/python -m pytest -m "not process and not slow"

# The layer contracts of pyproject.toml, checked on the package as pip installs
# it (auvhunt/ with every folder mapped into it), away from the source tree.
lint-imports: $(STAMP)
	rm -rf $(LAYERS) build  # build/: setuptools would copy modules since removed
	$(BIN)/pip install --quiet --no-deps --no-build-isolation --target $(LAYERS) .
	cd $(LAYERS) && PYTHONPATH=. $(CURDIR)/$(BIN)/lint-imports --no-cache $(CURDIR)/pyproject.toml

lint: lint-imports
	$(BIN)/ruff check auvhunt scenarios messages world agents channel engine fleet studies tests benchmarks research examples
	cd $(LAYERS) && MYPYPATH=. $(CURDIR)/$(BIN)/mypy --config-file $(CURDIR)/pyproject.toml -p auvhunt

bench: $(STAMP)
	$(BIN)/python benchmarks/montecarlo.py

reproduce: $(STAMP)
	$(BIN)/auvhunt reproduce --runs 100 --out out/reproduce

clean:
	rm -rf $(VENV) out build *.egg-info
