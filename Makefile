# Everything a fresh machine needs: `make test` and `make run` build .venv from the
# pinned set (constraints.txt) the first time, then run.
PYTHON ?= python3.11
VENV   := .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed

.PHONY: venv test run lint bench clean-cache

$(STAMP): pyproject.toml constraints.txt
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade "pip==26.1.1"
	$(PY) -m pip install --quiet -c constraints.txt -e ".[train,eval,dev,ray]"
	touch $(STAMP)

venv: $(STAMP)

test: $(STAMP)
	$(VENV)/bin/ruff check $(wildcard multiuav train eval tests benchmarks)
	$(PY) -m pytest -n 2 tests

lint: $(STAMP)
	$(VENV)/bin/ruff check $(wildcard multiuav train eval tests benchmarks)

run: $(STAMP)
	$(PY) -m multiuav.maps --scenario paper --height 100 --out results/maps

bench: $(STAMP)
	$(PY) benchmarks/bench_radiomap.py

clean-cache:
	rm -rf $${MULTIUAV_CACHE_DIR:-$${XDG_CACHE_HOME:-$$HOME/.cache}/multiuav}
