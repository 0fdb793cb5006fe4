# Everything a fresh machine needs: `make test` and `make run` build .venv from the
# pinned set (constraints.txt) the first time, then run.
SHELL  := /bin/bash
PYTHON ?= python3.11
VENV   := .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed

.PHONY: venv test run reproduce reproduce-dyna reproduce-mf study study-joint maps lint imports bench docs clean-cache

$(STAMP): pyproject.toml constraints.txt
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade "pip==26.1.1"
	$(PY) -m pip install --quiet -c constraints.txt -e ".[train,eval,dev,ray,torchrl,docs,benchmarl,rllib]"
	touch $(STAMP)

venv: $(STAMP)

test: $(STAMP)
	$(VENV)/bin/ruff check $(wildcard multiuav train eval tests benchmarks examples)
	$(VENV)/bin/lint-imports --no-logo
	$(PY) -m pytest -n 2 --maxschedchunk 1 tests
	$(MAKE) docs

lint: $(STAMP)
	$(VENV)/bin/ruff check $(wildcard multiuav train eval tests benchmarks examples)
	$(VENV)/bin/lint-imports --no-logo

# The import layers of pyproject.toml [tool.importlinter] (which package may import which).
imports: $(STAMP)
	$(VENV)/bin/lint-imports --no-logo

# The quick reproduction (reduced budgets, a few minutes on 2 cores): every figure and table.
run: $(STAMP)
	$(PY) -m eval.reproduce --quick

# Paper scale: the nine trainings x 3 seeds + evaluation (resumable, cached under results/cache).
reproduce: $(STAMP)
	$(PY) -m eval.reproduce --full

# The Dyna DDQN learners of the nine one-UAV tasks (smart / blind / optimal x T1 / T2 / T3),
# one training seed each (DYNA_SEED, default 0; seed k > 0 writes results/dyna-seed<k>:
# make reproduce-dyna DYNA_SEED=1), against their exact optima, and the paper's claims judged on them
# (README "Training"; about 7-9 min per run on one core, 9 runs in a row). A finished run (its
# manifest.json is written last) is kept; an unfinished one is trained again under its name.
DYNA_SEED ?= 0
DYNA_RUNS ?= results/dyna$(if $(filter-out 0,$(DYNA_SEED)),-seed$(DYNA_SEED))
reproduce-dyna: $(STAMP)
	@for m in smart blind optimal; do for t in T1 T2 T3; do \
	  run=$(DYNA_RUNS)/dyna_paper_$${m}_$$t; \
	  if [ -f $$run/manifest.json ]; then echo "$$run: done"; continue; fi; \
	  $(PY) -m train.dyna --config dyna/paper_$${m}_$$t --runs-dir $(DYNA_RUNS) \
	    --set ddqn.seed=$(DYNA_SEED) || exit 1; \
	done; done
	$(PY) -m eval.against_optimum $(DYNA_RUNS)/dyna_paper_* --episodes 200 \
	  | tee $(DYNA_RUNS)/against_optimum.txt
	$(PY) -m eval.optimum_claims --runs $(DYNA_RUNS) > $(DYNA_RUNS)/claims.json
	@echo "written: $(DYNA_RUNS)/against_optimum.txt, $(DYNA_RUNS)/claims.json"

# The model-free Double DQN with the advantage-learning target (docs/training.md) on the nine
# one-UAV tasks, MF_SEEDS training seeds each (python -m train, resumable: a finished run is kept,
# an interrupted one continues), against their exact optima: the table of REPRODUCTION.md.
MF_SEEDS ?= 0 1 2
MF_RUNS  ?= results/model-free
reproduce-mf: $(STAMP)
	@for s in $(MF_SEEDS); do for m in smart blind optimal; do for t in T1 T2 T3; do \
	  name=mf_paper_$${m}_$${t}_seed$$s; \
	  if [ -f $(MF_RUNS)/$$name/manifest.json ]; then echo "$(MF_RUNS)/$$name: done"; continue; fi; \
	  resume=$$([ -d $(MF_RUNS)/$$name ] && echo --resume); \
	  $(PY) -m train --config mf_paper_$${m}_$$t --name $$name --set seed=$$s \
	    --runs-dir $(MF_RUNS) --no-progress $$resume || exit 1; \
	done; done; done
	set -o pipefail; $(PY) -m eval.against_optimum $(MF_RUNS)/mf_paper_*/ --episodes 200 \
	  --table | tee $(MF_RUNS)/against_optimum.md.part
	mv $(MF_RUNS)/against_optimum.md.part $(MF_RUNS)/against_optimum.md
	@echo "written: $(MF_RUNS)/against_optimum.md"

# The multi-UAV study: N = 1..16, transfer, neighbour features, both couplings; then the
# learners beside the N-UAV yardsticks (study-joint).
study: $(STAMP)
	$(PY) -m eval.multi --full
	$(MAKE) study-joint

# The N-UAV learners at N = 1, 2, 4, 8, 16 on `paper` (its destination, random starts) and on
# `paper-multi` (a start and a destination per UAV): the CU learner (train.cu, about 5-15 min a
# run on one core; on `paper` trained under network_band and, for N > 1, under full_buffer: for
# one UAV the couplings are the same) and the pure parameter-shared DDQN (python -m train,
# resumable), for the smart rule and the optimal oracle, then both beside the yardsticks
# alone / selfish / reactive / coordinated of their rule under both couplings
# (eval.multi_joint, one folder per scenario and rule; the plans are cached on disk, the
# coordinated plans of N = 16 take about 10 min each). A finished CU run (its manifest.json is
# written last) is kept; an unfinished one is trained again under its name.
JOINT_N         ?= 1 2 4 8 16
JOINT_SCENARIOS ?= paper paper-multi
JOINT_RULES     ?= smart optimal
CU_RUNS         ?= results/cu
DDQN_RUNS       ?= results/ddqn-joint
study-joint: $(STAMP)
	@for r in $(JOINT_RULES); do for s in $(JOINT_SCENARIOS); do for n in $(JOINT_N); do \
	  for c in "" _full_buffer; do \
	  run=$(CU_RUNS)/cu_$${s}_$${r}_n$$n$$c; \
	  [ -f train/configs/cu/$${s}_$${r}_n$$n$$c.json ] || continue; \
	  if [ -f $$run/manifest.json ]; then echo "$$run: done"; else \
	    $(PY) -m train.cu --config cu/$${s}_$${r}_n$$n$$c --runs-dir $(CU_RUNS) || exit 1; fi; \
	  done; \
	  $(PY) -m train --config $${s}_$${r}_n$$n --runs-dir $(DDQN_RUNS) --resume || exit 1; \
	done; done; done
	@for r in $(JOINT_RULES); do for s in $(JOINT_SCENARIOS); do \
	  out=results/multi-joint/$$s$$([ $$r = smart ] || echo -$$r); \
	  $(PY) -m eval.multi_joint --scenario $$s --band-policy $$r --n $(JOINT_N) \
	    --runs $(CU_RUNS) $(DDQN_RUNS) --out $$out || exit 1; \
	done; done

maps: $(STAMP)
	$(PY) -m multiuav.maps --scenario paper --height 100 --out results/maps

bench: $(STAMP)
	$(PY) benchmarks/bench_radiomap.py
	$(PY) benchmarks/bench_grid.py

# The documentation site (Sphinx + Furo + MyST, docs/conf.py) into docs/_build/html/ (not
# committed); warnings are errors. The API reference is autodoc of the docstrings.
docs: $(STAMP)
	$(PY) -m sphinx -W --keep-going -b html docs docs/_build/html

clean-cache:
	rm -rf $${MULTIUAV_CACHE_DIR:-$${XDG_CACHE_HOME:-$$HOME/.cache}/multiuav}
