# smahc: `make demo`, `make test`, `make lint` (`make warm`: numba's cache only; `make fuzz`,
# `make journeys`: the long randomised fuzz run and the full matrix of user journeys).
# Each target creates .venv when missing (python3.11, falling back to python3) and installs the
# project once per change of pyproject.toml (stamp file). torch==2.13.0 is installed FIRST:
# these machines provide that CPU build from a local wheel, while a plain `torch` requirement
# would pull a multi-GB CUDA build.

VENV    := .venv
PY      := $(VENV)/bin/python
PIP     := $(PY) -m pip
STAMP   := $(VENV)/.smahc-installed
SMAHC   := $(VENV)/bin/smahc
# numba's cache of the time-integration and environment kernels, warmed by `smahc compile`
# (two processes) whenever a source changed: `make test` and `make demo` then load the kernels
# instead of compiling them one after the other in their own process (a failed warm-up does
# not stop them: they then compile what they need, and the next make tries again)
WARM    := $(VENV)/.smahc-kernels
SOURCES := $(shell find solver smahc_env -name '*.py')

.PHONY: test demo lint venv warm clean fuzz journeys

$(PY):
	python3.11 -m venv $(VENV) || python3 -m venv $(VENV)

$(STAMP): pyproject.toml | $(PY)
	$(PIP) install torch==2.13.0
	$(PIP) install -e ".[all]"
	touch $(STAMP)

venv: $(STAMP)

$(WARM): $(STAMP) $(SOURCES)
	$(SMAHC) compile && touch $(WARM) || echo "make: smahc compile failed; the tests compile what they need"

warm: $(WARM)

test: $(WARM)
	$(PY) -m pytest -q

# the randomised long fuzz run (issue 30): a fresh seed each time (printed; replay with
# SMAHC_FUZZ_SEED=N make fuzz), every fuzz test's examples times FUZZ_SCALE, the counts of
# inputs tried per target appended to fuzz-counts.txt
FUZZ_SCALE ?= 10
fuzz: $(WARM)
	@seed=$${SMAHC_FUZZ_SEED:-$$(od -An -N4 -tu4 /dev/urandom | tr -d ' ')}; \
	echo "make fuzz: seed $$seed, scale $(FUZZ_SCALE) (replay: SMAHC_FUZZ_SEED=$$seed make fuzz)"; \
	echo "# make fuzz: seed $$seed, scale $(FUZZ_SCALE), $$(date -u +%FT%TZ)" >> fuzz-counts.txt; \
	SMAHC_FUZZ_SEED=$$seed SMAHC_FUZZ_SCALE=$(FUZZ_SCALE) SMAHC_FUZZ_REPORT=fuzz-counts.txt \
		$(PY) -m pytest -q -m fuzz -p no:cacheprovider

# the whole matrix of user journeys (every preset, dT = 0 / pre- / postbuckled, a converged
# 12 x 12 shell); `make test` runs the cheap CI level
journeys: $(WARM)
	SMAHC_JOURNEYS=full $(PY) -m pytest -q tests/test_journeys.py

demo: $(WARM)
	$(SMAHC) reproduce --quick --out smahc-reproduce

lint: $(STAMP)
	$(VENV)/bin/ruff check .

clean:
	rm -rf build *.egg-info .pytest_cache .ruff_cache
