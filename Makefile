# The two commands a newcomer needs: `make demo` and `make test`. Each sets up .venv first.
VENV := .venv
STAMP := $(VENV)/.installed
PYTHON := $(VENV)/bin/python
# One BLAS/OpenMP thread for everything make runs (benchmarks included), unless the caller set
# any of these: the rule cog_ros/_threads.py applies to the console scripts.
ifeq ($(OPENBLAS_NUM_THREADS)$(OMP_NUM_THREADS)$(MKL_NUM_THREADS),)
export OPENBLAS_NUM_THREADS := 1
export OMP_NUM_THREADS := 1
export MKL_NUM_THREADS := 1
endif

.PHONY: demo test lint venv bags bench bench-accuracy bench-overload bench-dask soak clean

$(STAMP): requirements.txt setup.py scripts/bootstrap.sh
	@bash scripts/bootstrap.sh

venv: $(STAMP)

demo: $(STAMP)
	@$(VENV)/bin/cog-ros demo --out out/demo

lint: $(STAMP)
	@$(VENV)/bin/ruff check cog_ros msg_adapters test scripts benchmarks setup.py
	@$(VENV)/bin/ruff format --check --quiet cog_ros msg_adapters test scripts benchmarks setup.py

test: lint
	@$(PYTHON) -m pytest

# Regenerate the small procedural demo bags shipped in bags/ (deterministic).
bags: $(STAMP)
	@$(VENV)/bin/cog-ros synth stereo-demo -o bags/demo_stereo.mcap
	@$(VENV)/bin/cog-ros synth indoor-demo -o bags/demo_indoor.mcap

# Timings (medians, ratios vs the default configuration in the same process); not part of test.
bench: $(STAMP)
	@$(PYTHON) benchmarks/bench_scene_flow.py
	@$(PYTHON) benchmarks/bench_markers.py
	@$(PYTHON) benchmarks/bench_detection.py
	@$(PYTHON) benchmarks/bench_layout.py

# 30 Hz into each node (separate processes) for 60 s: output rate, latency, RSS, diagnostics.
bench-overload: $(STAMP)
	@$(PYTHON) benchmarks/bench_overload.py

# 1 vs 2 Dask workers on synth -> train -> eval of 120 synthetic frames (~15 min).
bench-dask: $(STAMP)
	@$(PYTHON) benchmarks/bench_dask.py

# The fuzz suite at >= 10,000 malformed messages per node (minutes; not part of test).
soak: $(STAMP)
	@COG_ROS_FUZZ_MESSAGES=10000 $(PYTHON) -m pytest -s -q test/nodes/test_fuzz_nodes.py

# Accuracy guard of the packaged detectors against benchmarks/detection_accuracy.json (minutes).
bench-accuracy: $(STAMP)
	@$(PYTHON) benchmarks/bench_detection_accuracy.py

clean:
	rm -rf $(VENV) out .pytest_cache .ruff_cache
