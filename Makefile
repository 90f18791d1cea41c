# The two commands of the README: `make demo` and `make test`. Both install what is missing first.
VENV := .venv
export MUJOCO_GL ?= osmesa

.PHONY: setup demo test bench clean

setup: $(VENV)/.installed

$(VENV)/.installed: requirements.lock requirements-bootstrap.lock pyproject.toml scripts/setup.sh
	bash scripts/setup.sh

demo: setup
	$(VENV)/bin/compose synth --out data/demo --videos 3 --seed 0
	$(VENV)/bin/compose run configs/local.yaml

test: setup
	$(VENV)/bin/python -m pytest -q

bench: setup
	$(VENV)/bin/python bench/run.py
	$(VENV)/bin/python bench/synth_generation.py

clean:
	rm -rf runs data/demo
