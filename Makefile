# The two commands of the README: `make demo` and `make test`. Both install what is missing first.
VENV := .venv
LEROBOT_VENV := .venv-lerobot
export MUJOCO_GL ?= osmesa

.PHONY: setup demo test test-fast check bench protocol clean

setup: $(VENV)/.installed

$(VENV)/.installed: requirements.lock requirements-bootstrap.lock pyproject.toml scripts/setup.sh scripts/debian.sh
	bash scripts/setup.sh

# lerobot's own reader checks our LeRobot exports; it lives in its own environment (its pins
# conflict with the main one) and only the tests use it.
$(LEROBOT_VENV)/.installed: requirements-lerobot.lock scripts/setup_lerobot.sh $(VENV)/.installed
	bash scripts/setup_lerobot.sh

demo: setup
	$(VENV)/bin/compose synth --out data/demo --videos 3 --seed 0 --overwrite
	$(VENV)/bin/compose run configs/local.yaml
	$(VENV)/bin/compose export lerobot configs/local.yaml --out runs/lerobot --overwrite
	$(VENV)/bin/compose export mcap configs/local.yaml --out runs/mcap --overwrite
	$(VENV)/bin/compose export report configs/local.yaml --out runs/report --overwrite

# Two pytest-xdist workers: each module on one worker, the Ray tests together (tests/conftest.py).
# TEST_WORKERS=0 runs the suite in this one process.
TEST_WORKERS ?= 2
test: setup $(LEROBOT_VENV)/.installed
	LEROBOT_PYTHON=$(abspath $(LEROBOT_VENV))/bin/python $(VENV)/bin/python -m pytest -q -n $(TEST_WORKERS) --dist loadgroup

# The quick tier while editing: no Ray, no lerobot, nothing that takes several seconds.
test-fast: setup
	$(VENV)/bin/python -m pytest -q -m "not slow and not ray and not lerobot"

# Lint, formatting and types (mypy strict on the engine and the stages).
check: setup
	$(VENV)/bin/ruff check .
	$(VENV)/bin/ruff format --check .
	$(VENV)/bin/mypy

# The evaluation protocol (docs/method.md): the selection corpora (seed 7, classic and diverse; seeds 19, 21, 23
# diverse for the rolling cue) make every choice, the first two the constant alpha; the test corpora are only reported,
# each with paired bootstrap intervals: runs/protocol/eval_<corpus>.json.
PROTOCOL_TESTS := test_9 test_11 test_13 test_15 test_17 test_25 test_27 \
	diverse_9 diverse_11 diverse_13 diverse_15 diverse_17 diverse_25 diverse_27
SELECT := --select-pred configs/protocol/selection.yaml --select-gt data/protocol/selection \
	--select-pred configs/protocol/selection_diverse.yaml --select-gt data/protocol/selection_diverse
protocol: setup
	$(VENV)/bin/compose synth --out data/protocol/selection --videos 16 --seed 7 --overwrite
	$(VENV)/bin/compose synth --out data/protocol/selection_diverse --videos 16 --seed 7 --variety diverse --overwrite
	$(VENV)/bin/compose run configs/protocol/selection.yaml --no-progress
	$(VENV)/bin/compose run configs/protocol/selection_diverse.yaml --no-progress
	for seed in 19 21 23; do \
	  $(VENV)/bin/compose synth --out data/protocol/selection_diverse_$$seed --videos 16 --seed $$seed --variety diverse \
	    --overwrite && $(VENV)/bin/compose run configs/protocol/selection_diverse_$$seed.yaml --no-progress || exit 1; \
	done
	for corpus in $(PROTOCOL_TESTS); do \
	  variety=$$(case $$corpus in diverse_*) echo diverse;; *) echo classic;; esac) && \
	  $(VENV)/bin/compose synth --out data/protocol/$$corpus --videos 16 --seed $${corpus##*_} --variety $$variety --overwrite && \
	  $(VENV)/bin/compose run configs/protocol/$$corpus.yaml --no-progress && \
	  $(VENV)/bin/compose eval --pred configs/protocol/$$corpus.yaml --gt data/protocol/$$corpus $(SELECT) \
	    --out runs/protocol/eval_$$corpus.json --overwrite || exit 1; \
	done

bench: setup
	$(VENV)/bin/python bench/run.py
	$(VENV)/bin/python bench/synth_generation.py
	$(VENV)/bin/python bench/compose_inference.py
	$(VENV)/bin/python bench/paper_training_step.py
	$(VENV)/bin/python bench/robot_checks.py
	$(VENV)/bin/python bench/mask_speed.py

clean:
	rm -rf runs data/demo
