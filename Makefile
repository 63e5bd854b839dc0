# Two commands on a fresh machine: `make run` (the main job) and `make test`.
VENV ?= .venv
PYTHON ?= python3
STAMP := $(VENV)/.installed

.PHONY: run sim test bench compose clean

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(VENV)/bin/pip install --quiet --upgrade pip
	$(VENV)/bin/pip install --quiet -e '.[test]'
	$(VENV)/bin/python -m scc.warmup   # compile the models now: the first run is then fast
	touch $(STAMP)

run: $(STAMP)  ## full SIL run of the paper's scenario (embedded Zenoh router, separate processes)
	$(VENV)/bin/scc sil configs/paper.yaml --out runs/paper --force

sim: $(STAMP)  ## the same scenario in the batch engine
	$(VENV)/bin/scc sim configs/paper.yaml

test: $(STAMP)
	$(VENV)/bin/python -m pytest

bench: $(STAMP)
	$(VENV)/bin/python bench/bench_engine.py

compose: $(STAMP)  ## the paper's scenario through docker-compose (needs a Docker daemon)
	COMPOSE_HTTP_TIMEOUT=900 docker-compose build
	COMPOSE_HTTP_TIMEOUT=900 docker-compose up --abort-on-container-exit --exit-code-from cc
	docker-compose down --volumes

clean:
	rm -rf $(VENV) runs
