# smahc: `make demo`, `make test`, `make lint` (`make warm`: numba's cache only).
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

.PHONY: test demo lint venv warm clean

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

demo: $(WARM)
	$(SMAHC) reproduce --quick --out smahc-reproduce

lint: $(STAMP)
	$(VENV)/bin/ruff check .

clean:
	rm -rf build *.egg-info .pytest_cache .ruff_cache
