# tinyoraac: every target installs what is missing into .venv first, then runs.
# BLAS is pinned to one thread for tests (shared 2-core machines; see docs/reliability.md).
PYTHON ?= python3
VENV   ?= .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed
ONE_THREAD := OMP_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1 MKL_NUM_THREADS=1

.PHONY: install car test test-full bench fingerprints notebooks data clean

install: $(STAMP)

$(STAMP): pyproject.toml
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet -e '.[dev]'
	touch $(STAMP)

car: $(STAMP)            ## the main job: Table 2 on the car (about 5½ minutes)
	$(ONE_THREAD) $(PY) -m tinyoraac.car $(ARGS)

# test processes (pytest-xdist); 0: the suite in this one process (docs/reliability.md, Tests)
JOBS   ?= 0

test: $(STAMP)           ## the test suite, as CI runs it (JOBS=2: two test processes, one BLAS thread each)
	$(ONE_THREAD) $(PY) -m pytest -q -n $(JOBS) --dist worksteal $(ARGS)

test-full: $(STAMP)      ## also the full-size studies marked slow
	$(ONE_THREAD) TINYORAAC_FULL=1 $(PY) -m pytest -q -n $(JOBS) --dist worksteal $(ARGS)

bench: $(STAMP)          ## speed figures (prints thread counts it used)
	@for b in benchmarks/bench_*.py; do echo "== $$b"; $(PY) $$b $(ARGS) || exit 1; done

fingerprints: $(STAMP)   ## every number bit for bit against benchmarks/fingerprints.json (same machine only)
	$(ONE_THREAD) $(PY) benchmarks/fingerprints.py --check benchmarks/fingerprints.json

notebooks: $(STAMP)      ## execute every notebook in place
	$(ONE_THREAD) $(PY) -m jupyter nbconvert --to notebook --execute --inplace notebooks/*.ipynb

data: $(STAMP)           ## build the six MuJoCo datasets into the user cache
	$(PY) -m tinyoraac.data make all

clean:
	rm -rf $(VENV) .pytest_cache build *.egg-info
