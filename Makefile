# smahc: `make demo`, `make test`, `make lint`.
# Each target creates .venv when missing (python3.11, falling back to python3) and installs the
# project once per change of pyproject.toml (stamp file). torch==2.13.0 is installed FIRST:
# these machines provide that CPU build from a local wheel, while a plain `torch` requirement
# would pull a multi-GB CUDA build.

VENV    := .venv
PY      := $(VENV)/bin/python
PIP     := $(PY) -m pip
STAMP   := $(VENV)/.smahc-installed
SMAHC   := $(VENV)/bin/smahc

.PHONY: test demo lint venv clean

$(PY):
	python3.11 -m venv $(VENV) || python3 -m venv $(VENV)

$(STAMP): pyproject.toml | $(PY)
	$(PIP) install torch==2.13.0
	$(PIP) install -e ".[all]"
	touch $(STAMP)

venv: $(STAMP)

test: $(STAMP)
	$(PY) -m pytest -q

demo: $(STAMP)
	$(SMAHC) reproduce --quick --out smahc-reproduce

lint: $(STAMP)
	$(VENV)/bin/ruff check .

clean:
	rm -rf build *.egg-info .pytest_cache .ruff_cache
