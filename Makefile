# Two commands do all set-up on a fresh machine (Python >= 3.10 with venv):
#   make run    the main job: the shipped `insertion` scene, the default controller (qp) beside the baselines, results printed
#   make test   the test suite (what CI runs)
VENV ?= .venv
PY := $(VENV)/bin/python

.PHONY: run test bench chromium

$(VENV)/.installed: pyproject.toml
	python3 -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e ".[test]"
	touch $@

# --force: each run replaces the previous result in runs/insertion-compare/
run: $(VENV)/.installed
	$(VENV)/bin/flexopt compare insertion --jobs 2 --force

# headless Chromium, for the test that renders the HTML view (Debian's package; needs root)
chromium:
	@command -v chromium >/dev/null || { apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium; }

# the whole suite, on every core: about 4 min on the 2-core development machine with warm caches, 7 min in a fresh clone (402 s, empty compile caches)
test: $(VENV)/.installed chromium
	$(VENV)/bin/pytest

bench: $(VENV)/.installed
	$(PY) benchmarks/run.py
