# cpsdiff: every target sets up .venv by itself through the stamp file.
PYTHON ?= python3
VENV   ?= .venv
PY     := $(VENV)/bin/python
CPSDIFF := $(VENV)/bin/cpsdiff
STAMP  := $(VENV)/.setup-stamp

.PHONY: setup test docs-test demo bench clean real

setup: $(STAMP)

# the C modules setup.py builds (and the header they share): a change to one rebuilds them
NATIVE := $(wildcard aircraft/*.c aircraft/links/*.c sitl/*.c sitl/*/*.c) aircraft/native.h

# Dependencies from PyPI through uv (itself from PyPI: it downloads in parallel, a fresh set-up in
# about a minute instead of three or four); pip does the same when uv cannot be had or fails (an index
# only pip is configured for). MAVProxy without its GUI dependencies (docs/clients.md).
PIP_DEPS  := -e '.[dev,ray]'
MAVPROXY  := 'MAVProxy>=1.8.75,<1.9'
$(STAMP): pyproject.toml setup.py $(NATIVE)
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	if $(PY) -m pip install --quiet 'uv>=0.4,<1' && $(PY) -m uv pip install --quiet --python $(PY) $(PIP_DEPS) \
	    && $(PY) -m uv pip install --quiet --python $(PY) --no-deps $(MAVPROXY); then :; else \
	  echo "setup: uv did not install the dependencies; pip does (slower)"; \
	  $(PY) -m pip install --quiet $(PIP_DEPS) && $(PY) -m pip install --quiet --no-deps $(MAVPROXY); fi
	touch $(STAMP)

test: $(STAMP)
	$(PY) -m pytest $(PYTEST_ARGS)

# The docs are tests: every command of README.md and docs/*.md run as written, from a throw-away copy
# of the repository, with the campaign-size knobs of docs/testing.md (tests/doccmds.py; DOCS_ARGS,
# e.g. DOCS_ARGS="--list" or DOCS_ARGS="--only fly README.md").
docs-test: $(STAMP)
	$(PY) -m tests.doccmds $(DOCS_ARGS)

bench: $(STAMP)
	$(CPSDIFF) bench $(BENCH_ARGS)

# The main job on the built-in autopilots, in a few minutes: the paper's Fig. 3 mission flown on
# both, then an adaptive-random-search campaign on the paper's input space, then its report.
DEMO ?= runs/demo
demo: $(STAMP)
	@mkdir -p $(DEMO)
	$(CPSDIFF) fly --scenario scenarios/fig3.yaml --mission horizontal --out $(DEMO)/horizontal
	$(CPSDIFF) search --scenario scenarios/paper.yaml --algorithm ar --iterations 12 --seed 1 \
	    --db $(DEMO)/demo.db --resume
	@$(call REPORT,$(DEMO)/demo.db,$(DEMO)/report)

clean:
	rm -rf $(VENV) build *.egg-info .pytest_cache

# Real ArduCopter against real PX4 (AC, PX4 as above) on the smoke mission, three flights: their
# spread, then Fig. 3's horizontal mission.
real: $(STAMP)
	@mkdir -p $(DEMO)
	$(CPSDIFF) fly --scenario scenarios/smoke.yaml --a arducopter:$(AC) --b px4:$(PX4) \
	    --repeats 3 --out $(DEMO)/real-smoke
	$(CPSDIFF) fly --scenario scenarios/fig3.yaml --mission horizontal --a arducopter:$(AC) \
	    --b px4:$(PX4) --out $(DEMO)/real-horizontal

# Fidelity of the built-ins against the real autopilots (AC, PX4 below): Fig. 3's missions and
# FIDELITY_N paper-space inputs (the first of a random campaign with seed 1), each flown once on the
# built-in pair and FIDELITY_REPEATS times on the real pair, into $(RESULTS)/fidelity.db (re-running
# continues it), then its report. Slow: about an hour on two workers (docs/fidelity.md).
FIDELITY_N       ?= 30
FIDELITY_REPEATS ?= 2
.PHONY: fidelity
fidelity: $(STAMP)
	@mkdir -p $(RESULTS)
	$(CPSDIFF) fidelity --scenario scenarios/fig3.yaml --sample $(FIDELITY_N) --seed 1 --space scenarios/paper.yaml \
	    --real-a arducopter:$(AC) --real-b px4:$(PX4) --repeats $(FIDELITY_REPEATS) \
	    $(if $(WORKERS),--workers $(WORKERS)) --db $(RESULTS)/fidelity.db --resume
	@$(call REPORT,$(RESULTS)/fidelity.db,$(RESULTS)/fidelity-report)

# -- search campaigns ----------------------------------------------------------------------------
# make random | hcrr | ar | tpe | cmaes | surrogate   one campaign: ITER evaluations, seed SEED, on SCENARIO,
#                                         stored in results/<algorithm>.db, then its report
# make compare                            every algorithm x seeds 1..SEEDS (the paper's trials),
#                                         one database per algorithm in results/compare/, one report
# Re-running a target continues its campaigns (--resume); delete results/ to start afresh.
# REAL=1 runs them on real ArduCopter against real PX4 (scenarios/paper-real.yaml, results/real/).
# ITER=30 for one campaign (minutes here); make compare is a study of publishable size unless given:
# ITER=100 SEEDS=10, every algorithm (about 3 hours on this 2-core machine, docs/search.md; CI runs
# it as ITER=2 SEEDS=1). WORKERS= paired runs in parallel.
# REAL=1: the same campaigns on the real autopilots, ArduCopter (AC) against PX4 (PX4): the
# shared builds next to this repository unless given (make ar REAL=1 AC=PATH PX4=PATH).
REAL       ?=
AC         ?= ../shared/autopilots/arducopter-master
PX4        ?= ../shared/autopilots/px4-main
ifneq ($(REAL),)
SCENARIO   ?= scenarios/paper-real.yaml
RESULTS    ?= results/real
REAL_ARGS  := --a arducopter:$(AC) --b px4:$(PX4)
endif
SCENARIO   ?= scenarios/paper.yaml
ITER       ?= 30
SEED       ?= 1
SEEDS      ?= 10
WORKERS    ?=
RESULTS    ?= results
ALGORITHMS ?= random hcrr ar tpe cmaes surrogate
SEARCH_ARGS ?=
# CONFIRM_TOP=K CONFIRM_REPEATS=R: how many of each campaign's best findings are flown again, and how
# often (default: the scenario's search.confirm, 3 x 3)
CONFIRM_TOP     ?=
CONFIRM_REPEATS ?=
COMPARE_ITER = $(if $(filter command line environment,$(origin ITER)),$(ITER),100)
SEARCH = $(CPSDIFF) search --scenario $(SCENARIO) $(REAL_ARGS) $(if $(WORKERS),--workers $(WORKERS)) --resume \
	$(if $(CONFIRM_TOP),--confirm-top $(CONFIRM_TOP)) $(if $(CONFIRM_REPEATS),--confirm-repeats $(CONFIRM_REPEATS)) $(SEARCH_ARGS)
# $(call REPORT,DBS,OUT): the report, once `cpsdiff report` exists (skipped with a note until then).
REPORT = if $(CPSDIFF) report --help >/dev/null 2>&1; then $(CPSDIFF) report $(1) --out $(2); \
	else echo "cpsdiff report is not available yet: no report in $(2)"; fi

.PHONY: random hcrr ar tpe cmaes surrogate compare

random hcrr ar tpe cmaes surrogate: $(STAMP)
	@mkdir -p $(RESULTS)
	$(SEARCH) --algorithm $@ --iterations $(ITER) --seed $(SEED) --db $(RESULTS)/$@.db
	@$(call REPORT,$(RESULTS)/$@.db,$(RESULTS)/$@-report)

compare: $(STAMP)
	@mkdir -p $(RESULTS)/compare
	@set -e; start=$$(date +%s); for alg in $(ALGORITHMS); do for seed in $$(seq 1 $(SEEDS)); do \
	  echo "== $$alg seed $$seed: $(COMPARE_ITER) evaluations"; \
	  $(SEARCH) --algorithm $$alg --iterations $(COMPARE_ITER) --seed $$seed --db $(RESULTS)/compare/$$alg.db; \
	done; done; t=$$(( $$(date +%s) - start )); \
	echo "compare: $(words $(ALGORITHMS)) algorithms x $(SEEDS) seeds x $(COMPARE_ITER) evaluations in $$((t / 60)) min $$((t % 60)) s"
	@$(call REPORT,$(foreach a,$(ALGORITHMS),$(RESULTS)/compare/$(a).db),$(RESULTS)/compare/report)
