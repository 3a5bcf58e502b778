# The README's two commands: `make bake` and `make test`. Both create .venv when it is missing and
# install the exact versions of requirements/constraints.txt (reinstalled when it or pyproject.toml
# changes). `make test-latest` runs the suite on the newest releases instead, in .venv-latest;
# `make constraints` writes requirements/constraints.txt anew from the newest releases.
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
CONSTRAINTS := requirements/constraints.txt
PIN := -c $(CONSTRAINTS) --build-constraint $(CONSTRAINTS)
LATEST := .venv-latest
FRESH := .venv-constraints
SAMPLE := sample_envmaps/sun_sky.hdr
OUT := out

.PHONY: bake test test-fast lint test-latest constraints samples figures bench clean

$(VENV)/.installed: pyproject.toml $(CONSTRAINTS)
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade -c $(CONSTRAINTS) pip setuptools
	$(PY) -m pip install --quiet $(PIN) -e '.[test]'
	touch $@

bake: $(VENV)/.installed
	$(VENV)/bin/cubebake warmup
	$(VENV)/bin/cubebake bake $(SAMPLE) -o $(OUT)

# The kernels compiled once per machine (cubebake warmup: in parallel; nothing when up to date),
# so that the suite's own processes load them.
test: $(VENV)/.installed lint
	$(VENV)/bin/cubebake warmup
	$(PY) -m pytest -q tests

# Everyday work: every test but those marked slow (the accuracy matrix beyond 16 faces, cold
# compiles in fresh processes, the browser); under a minute on 2 cores once the kernels are warm.
test-fast: $(VENV)/.installed lint
	$(VENV)/bin/cubebake warmup -q
	$(PY) -m pytest -q -m "not slow" tests

# ruff (pyproject.toml [tool.ruff]): the lint rules and the formatter's layout, checked, not applied;
# `$(VENV)/bin/ruff format .` and `$(VENV)/bin/ruff check --fix .` apply them.
lint: $(VENV)/.installed
	$(VENV)/bin/ruff check -q .
	$(VENV)/bin/ruff format -q --check .

# The newest release of every dependency, no constraints, in a venv of its own (with its own numba
# cache, so that .venv's stays warm). Run it before `make constraints`, and monthly / before a release.
test-latest:
	test -x $(LATEST)/bin/python || $(PYTHON) -m venv $(LATEST)
	$(LATEST)/bin/python -m pip install --quiet --upgrade pip
	$(LATEST)/bin/python -m pip install --quiet --upgrade --upgrade-strategy eager -e '.[test]'
	$(LATEST)/bin/python -m pip freeze --exclude-editable
	NUMBA_CACHE_DIR=$(abspath $(LATEST))/numba-cache $(LATEST)/bin/python -m pytest -q tests

# requirements/constraints.txt from a fresh venv without constraints: the newest pip and setuptools
# (the build backend), then cubebake with its test extras and everything they pull in.
constraints:
	rm -rf $(FRESH)
	$(PYTHON) -m venv $(FRESH)
	$(FRESH)/bin/python -m pip install --quiet --upgrade pip setuptools
	$(FRESH)/bin/python -m pip install --quiet -e '.[test]'
	mkdir -p $(dir $(CONSTRAINTS))
	{ echo "# Exact versions for a cubebake development install: every runtime and test dependency,"; \
	  echo "# transitive ones included (pip install -c), and pip and the build backend setuptools"; \
	  echo "# (pip install --build-constraint). Written by \`make constraints\` on $$(date -u +%Y-%m-%d) with"; \
	  echo "# Python $$($(FRESH)/bin/python -c 'import platform; print(platform.python_version(), platform.system(), platform.machine())'):"; \
	  echo "# a fresh venv, pip install --upgrade pip setuptools, pip install -e '.[test]',"; \
	  echo "# pip freeze --all --exclude-editable. Do not edit by hand; see README (Install)."; \
	  $(FRESH)/bin/python -m pip freeze --all --exclude-editable; } > $(CONSTRAINTS).tmp
	mv $(CONSTRAINTS).tmp $(CONSTRAINTS)
	rm -rf $(FRESH)
	cat $(CONSTRAINTS)

samples: $(VENV)/.installed
	$(PY) sample_envmaps/generate.py

figures: $(VENV)/.installed
	$(PY) docs/figures.py

bench: $(VENV)/.installed
	$(PY) bench/run.py

# Coverage-guided fuzzing of the readers (tests/fuzz/fuzz_readers.py, docs/fuzzing.md) for
# FUZZ_SECONDS (default 30 minutes) on one core; atheris goes into .venv only, it is no dependency.
# Inputs that make a reader misbehave are saved in .fuzz/crashes/; the corpus grows in .fuzz/corpus.
FUZZ := .fuzz
FUZZ_SECONDS ?= 1800
ATHERIS := atheris==3.0.0

.PHONY: fuzz
fuzz: $(VENV)/.installed
	$(PY) -m pip install --quiet $(ATHERIS)
	$(PY) tests/fuzz/fuzz_readers.py --make-corpus $(FUZZ)/corpus
	mkdir -p $(FUZZ)/crashes
	$(PY) tests/fuzz/fuzz_readers.py $(FUZZ)/corpus -max_total_time=$(FUZZ_SECONDS) -timeout=30 \
		-rss_limit_mb=8192 -max_len=65536 -artifact_prefix=$(FUZZ)/crashes/ -print_final_stats=1

clean:
	rm -rf $(OUT)
