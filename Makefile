# Quick start: `make sim` (a full local SITL flight, log and review) and `make test`.
PYTHON ?= python3
VENV ?= .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed-stamp

.PHONY: test sim lint bench clean docker-test campaign

# The main job: the paper's trajectory under Scenario 2 loads with the robust preset, through the
# real processes (sitl + autopilot in lockstep + logger), then the log review; fails if the RMS
# position error after 10 s exceeds 5 cm. `make sim CONTROLLER=NAME` flies another control law
# (paper, robust, leso, ftdo, pid, indi, se3, or module:Class; docs/scenario5.md), reviewed without the 5 cm limit.
CONTROLLER ?= robust
SIM_LIMIT := $(if $(filter robust,$(CONTROLLER)),--limit 'rms_position_error_m<=0.05',)
SIM_ARGS ?= --scenario scenario2 --controller $(CONTROLLER) --review $(SIM_LIMIT)
sim: $(STAMP)
	$(VENV)/bin/glmav-stack up $(SIM_ARGS)

$(STAMP): pyproject.toml
	@test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e '.[test]'
	@touch $@

# A small Monte Carlo campaign (< 1 min on 2 cores): paper vs robust under a wrong model, rotor
# lag, random loads and noise, on a local Dask cluster -> runs/campaign-quick/report.html.
campaign: $(STAMP)
	$(VENV)/bin/glmav-campaign experiments/campaign/specs/quick.toml --out runs/campaign-quick

test: $(STAMP)
	$(PY) -m ruff check --quiet .
	$(PY) -m pytest -q

lint: $(STAMP)
	$(PY) -m ruff check .

# The docker compose stack end to end (docker/test.sh): offline image build, compose up, a mission
# flown from the host, the logger's .tlog checked, the autopilot crashed and restarted, down -v.
# Needs a Docker engine (or root and ../shared/ci/docker-engine.sh, which provides one).
docker-test: $(STAMP)
	PYTHON=$(abspath $(PY)) docker/test.sh

bench: $(STAMP)
	@for b in bench/bench_*.py; do echo "== $$b"; $(PY) $$b || exit 1; done

clean:
	rm -rf $(VENV) build *.egg-info .pytest_cache .ruff_cache
