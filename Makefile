# Set-up is automatic: every target creates .venv and installs what is missing.
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: venv lock test curves curves-quick curves-channels lint bench clean

# Everything comes from requirements.lock (hashes checked); the project itself is installed editable on
# top, without resolving anything again.
$(STAMP): requirements.lock pyproject.toml
	test -x $(BIN)/python || $(PY) -m venv $(VENV)
	$(BIN)/python -m pip install -q --require-hashes --no-deps -r requirements.lock
	$(BIN)/python -m pip install -q --no-deps --no-build-isolation -e .
	touch $(STAMP)

venv: $(STAMP)

test: $(STAMP)
	$(BIN)/python -m pytest

# Figs. 1-2: HC (MMSE) and HC (2 Phase) with the paper's shared knowledge (their default, info=shared) and
# decentralized, HC (Search) decentralized (its default) and with shared knowledge (info=shared; the legend
# marks every shared-knowledge scheme), and the zoo index's learned models of the default and
# snr-conditioned recipes (each at the points its rows name). Each point runs until 1000 failures (a 95 %
# interval of about +-6 % of P_fail), at least 10^4 and at most 10^6 episodes: where the cap binds, P_fail
# < 10^-3 is known to the Wilson interval of 10^6 episodes (below 3.7*10^-6 with no failure). Resumable
# (OUT/points/); curves-quick: a cap of 10^5 episodes, in results/curves-quick.
CURVES_ARGS := --policies hc-mmse hc-2phase hc-mmse:info=decentralized hc-2phase:info=decentralized hc-search hc-search:info=shared --zoo runs/zoo/index.csv --zoo-recipe default snr-conditioned --target-failures 1000 --min-episodes 10000 --max-episodes 1000000

curves: $(STAMP)
	$(BIN)/effcomm curves --out results/curves $(CURVES_ARGS)

curves-quick: $(STAMP)
	$(BIN)/effcomm curves --out results/curves-quick $(CURVES_ARGS) --max-episodes 100000

# Figs. 1-2 off AWGN, each point until 200 failures (about +-14 %), at most 10^5 episodes, into
# results/curves-channels/ (resumable): the files docs/figures/fig{1,2}_<channel>.{png,csv}. On flat
# Rayleigh fading with receiver CSI, fast and block, against the average SNR -4 ... 14 dB (Fig. 2 at 0 dB),
# the heuristics that run there (hc-search:info=shared runs on AWGN only) and, on fast fading, the zoo's
# default-recipe models of that channel (5 dB), each heuristic also on AWGN at Fig. 1's
# SNRs (dashed, --awgn-reference; evaluated once for both fadings). On the BSC and the BEC with 8 bits a
# step, HC (Bits) against pb (Fig. 2 at pb = 0.1 on the BSC and 0.7 on the BEC, where it fails in a few
# per cent of the episodes of seed 1).
CHANNEL_RULE := --target-failures 200 --max-episodes 100000
RAYLEIGH_CURVES_ARGS := --channel rayleigh --policies hc-mmse hc-2phase hc-mmse:info=decentralized hc-2phase:info=decentralized hc-search --snr-min -4 --snr-max 14 --snr-step 2 --awgn-reference
BSC_CURVES_ARGS := --channel bsc --bits 8 --policies hc-bits --pb-values 0.01 0.02 0.05 0.1 0.15 0.2 0.25 0.3 --fig2-pb 0.1
# The BSC with 4 bits a step: HC (Bits) and the zoo's guarded-best models of that channel (spike guard and early
# stopping of the warm start; listed at pb 0.02 ... 0.2), Fig. 2 at their training point pb = 0.05.
BSC4_CURVES_ARGS := --channel bsc --bits 4 --policies hc-bits --pb-values 0.02 0.05 0.1 0.15 0.2 --fig2-pb 0.05 --zoo runs/zoo/index.csv --zoo-recipe guarded-best
# The Z channel with 4 bits a step: no heuristic runs there (HC (Bits) refuses it, with a notice); the zoo's
# guarded-best models of that channel (trained at pb 0.1, listed at pb 0.05 ... 0.4).
ZC4_CURVES_ARGS := --channel zc --bits 4 --policies hc-bits --pb-values 0.05 0.1 0.15 0.2 0.3 0.4 --fig2-pb 0.1 --zoo runs/zoo/index.csv --zoo-recipe guarded-best
BEC_CURVES_ARGS := --channel bec --bits 8 --policies hc-bits --pb-values 0.1 0.2 0.3 0.4 0.5 0.6 0.7 0.8 0.9 --fig2-pb 0.7
# The BEC with 4 bits a step: HC (Bits) and the zoo's small-step-best models of that channel (the warm start's
# first stage at a third of the default step size, early stopping; trained at pb 0.5, listed at 0.3 ... 0.7).
BEC4_CURVES_ARGS := --channel bec --bits 4 --policies hc-bits --pb-values 0.3 0.4 0.5 0.6 0.7 --fig2-pb 0.5 --zoo runs/zoo/index.csv --zoo-recipe small-step-best
# Block fading without receiver CSI: the pilot receivers (eight pilot steps, then coherent decoding with the
# MMSE gain estimate) and the zoo's default-recipe models of that channel (trained at 5 dB, listed at 4 ... 6).
NOCSI_CURVES_ARGS := --channel rayleigh --fading block --no-csi --policies hc-mmse:info=decentralized,pilot=8 hc-2phase:info=decentralized,pilot=8 --snr-min -4 --snr-max 14 --snr-step 2 --zoo runs/zoo/index.csv

curves-channels: $(STAMP)
	$(BIN)/effcomm curves --out results/curves-channels $(RAYLEIGH_CURVES_ARGS) --fading fast --zoo runs/zoo/index.csv $(CHANNEL_RULE)
	$(BIN)/effcomm curves --out results/curves-channels $(RAYLEIGH_CURVES_ARGS) --fading block $(CHANNEL_RULE)
	$(BIN)/effcomm curves --out results/curves-channels $(BSC_CURVES_ARGS) $(CHANNEL_RULE)
	$(BIN)/effcomm curves --out results/curves-channels $(BSC4_CURVES_ARGS) $(CHANNEL_RULE)
	$(BIN)/effcomm curves --out results/curves-channels $(ZC4_CURVES_ARGS) $(CHANNEL_RULE)
	$(BIN)/effcomm curves --out results/curves-channels $(BEC_CURVES_ARGS) $(CHANNEL_RULE)
	$(BIN)/effcomm curves --out results/curves-channels $(BEC4_CURVES_ARGS) $(CHANNEL_RULE)
	$(BIN)/effcomm curves --out results/curves-channels $(NOCSI_CURVES_ARGS) $(CHANNEL_RULE)

# Lint and type checks (CI runs them after the tests, .ci/run); both run even if the first fails.
lint: $(STAMP)
	$(BIN)/ruff check effcomm agents tests benchmarks; r=$$?; \
	$(BIN)/mypy effcomm agents benchmarks/bench_eval.py benchmarks/bench_search_kernel.py \
		benchmarks/bench_rmaddpg.py benchmarks/bench_curves_floor.py \
		benchmarks/ablation_search.py benchmarks/shared_vs_decentralized.py || r=1; exit $$r

# Refresh requirements.lock from pyproject.toml (pip-tools, in its own .venv-lock): every package the dev
# extra needs (it holds every extra), with hashes; torch pinned to its CPU build by constraints.txt. The
# project's reference to itself (an extra naming effcomm[rl]) is dropped from the output. Pins stay where
# pyproject.toml still allows them; `make lock LOCK_ARGS=--upgrade` moves every package to its newest release.
LOCK_VENV := .venv-lock
lock:
	test -x $(LOCK_VENV)/bin/python || $(PY) -m venv $(LOCK_VENV)
	$(LOCK_VENV)/bin/python -m pip install -q pip==26.3.1 pip-tools==7.7.0
	CUSTOM_COMPILE_COMMAND="make lock" $(LOCK_VENV)/bin/pip-compile -q --extra dev --generate-hashes --allow-unsafe --strip-extras \
		--no-emit-find-links --no-emit-index-url -c constraints.txt -o requirements.lock $(LOCK_ARGS) pyproject.toml
	sed -i '/^# WARNING: pip install will require the following package to be hashed/,/^    # via effcomm/d' \
		requirements.lock

bench: $(STAMP)
	$(BIN)/python benchmarks/bench_eval.py

clean:
	rm -rf $(VENV) $(LOCK_VENV) results
