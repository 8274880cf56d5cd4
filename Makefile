# Set-up is automatic: every target creates .venv and installs what is missing.
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: venv test curves curves-quick lint bench clean

$(STAMP): pyproject.toml constraints.txt
	test -x $(BIN)/python || $(PY) -m venv $(VENV)
	$(BIN)/pip install -q --upgrade pip
	$(BIN)/pip install -q -c constraints.txt torch==2.13.0
	$(BIN)/pip install -q -c constraints.txt -e '.[dev]'
	touch $(STAMP)

venv: $(STAMP)

test: $(STAMP)
	$(BIN)/python -m pytest

# Figs. 1-2: HC (MMSE), HC (2 Phase), HC (Search) and the zoo index's learned models of the default and
# snr-conditioned recipes (each at the points its rows name), 10^6 episodes a point; resumable (OUT/points/);
# curves-quick: 10^5 episodes, in results/curves-quick.
CURVES_ARGS := --policies hc-mmse hc-2phase hc-search --zoo runs/zoo/index.csv --zoo-recipe default snr-conditioned

curves: $(STAMP)
	$(BIN)/effcomm curves --out results/curves $(CURVES_ARGS)

curves-quick: $(STAMP)
	$(BIN)/effcomm curves --out results/curves-quick $(CURVES_ARGS) --episodes 100000

# Lint and type checks (CI runs them after the tests, .ci/run); both run even if the first fails.
lint: $(STAMP)
	$(BIN)/ruff check effcomm agents tests benchmarks; r=$$?; \
	$(BIN)/mypy effcomm agents benchmarks/bench_eval.py benchmarks/bench_search_kernel.py \
		benchmarks/bench_rmaddpg.py benchmarks/bench_curves_floor.py \
		benchmarks/ablation_search.py || r=1; exit $$r

bench: $(STAMP)
	$(BIN)/python benchmarks/bench_eval.py

clean:
	rm -rf $(VENV) results
