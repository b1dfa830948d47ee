# Two commands do all set-up on a fresh machine (Python >= 3.10 with venv):
#   make run    the main job: the shipped `insertion` scene, the default controller (qp) beside the baselines, results printed
#   make test   the test suite without the tests marked slow (.ci/run runs it, then those: `.venv/bin/pytest -m slow`)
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

# headless Chromium and its WebDriver, for the (slow) tests that render the HTML view and drive the console
# (Debian's packages; needs root); .ci/run installs them
chromium:
	@{ command -v chromium && command -v chromedriver; } >/dev/null || { apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium chromium-driver; }

# the suite without the tests marked slow, on every core: about 110 s on the 2-core development machine in
# a fresh clone; the slow tests (`.venv/bin/pytest -m slow`) take about 5 min more
test: $(VENV)/.installed
	$(VENV)/bin/pytest -m "not slow"

bench: $(VENV)/.installed
	$(PY) benchmarks/run.py
