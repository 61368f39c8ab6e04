# The two commands of the README: `make demo` and `make test`.
# Both create .venv themselves from the lock file (requirements/lock.txt: the exact versions that were
# tested; the virtualenv is rebuilt whenever the lock changes) and install the Debian packages that
# offscreen rendering needs (Mesa's OSMesa and EGL) and the headless browser, when missing.
# `make test-compat` runs the MuJoCo and CLI tests on the lowest supported versions (requirements/lowest.txt)
# and on the newest ones published today; `make lock` refreshes both locks on purpose.
PYTHON ?= python3
VENV   := .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed
LOCK   := requirements/lock.txt
LOWEST := requirements/lowest.txt
# the lock tool (uv's `pip compile`), itself pinned; it lives in a virtualenv of its own
UV_VERSION := 0.13.15
TOOLS  := .venv-tools
# the compatibility virtualenvs
VENV_LOWEST := .venv-lowest
VENV_NEWEST := .venv-newest
EXTRAS := dask,speed,xlsx,uff,test
DEMO_DIR ?= demo-output
DEB_PACKAGES := libosmesa6 libegl1 libegl-mesa0 libopengl0 libgbm1 libgl1-mesa-dri libglx-mesa0
# the headless browser of tests/test_html_report.py (driven by playwright, pointed at /usr/bin/chromium)
BROWSER_PACKAGES := chromium

.PHONY: demo test test-fast docs test-compat test-compat-lowest test-compat-newest lock system-deps venv clean bench \
	mjcf-models

system-deps:
	@missing=""; for p in $(DEB_PACKAGES) $(BROWSER_PACKAGES); do dpkg -s $$p >/dev/null 2>&1 || missing="$$missing $$p"; done; \
	if [ -n "$$missing" ]; then \
	  echo "installing Debian packages:$$missing"; \
	  SUDO=""; [ "$$(id -u)" = 0 ] || SUDO=sudo; \
	  $$SUDO apt-get update -qq && DEBIAN_FRONTEND=noninteractive $$SUDO apt-get install -y -qq $$missing >/dev/null; \
	fi

$(STAMP): $(LOCK) pyproject.toml
	rm -rf $(VENV)
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q -r $(LOCK)
	$(PY) -m pip install -q --no-deps -e .
	touch $(STAMP)

venv: $(STAMP)

demo: system-deps venv
	@mkdir -p $(DEMO_DIR)
	$(VENV)/bin/engsim solve --example v6-diesel | tee $(DEMO_DIR)/v6-diesel-report.txt
	$(VENV)/bin/engsim solve --example v6-diesel --json -o $(DEMO_DIR)/v6-diesel.json
	$(VENV)/bin/engsim convert --example v6-diesel -o $(DEMO_DIR)/v6-diesel.toml
	$(VENV)/bin/engsim mjcf --example v6-diesel -o $(DEMO_DIR)/v6-diesel-tendon.xml
	$(VENV)/bin/engsim verify --example v6-diesel | tee $(DEMO_DIR)/v6-diesel-verify.txt
	$(VENV)/bin/engsim picture --example v6-diesel --axes -o $(DEMO_DIR)/v6-diesel-axes.png
	$(VENV)/bin/engsim frf --example v6-diesel --excite torque:y --fmin 1 --fmax 50 --idle-rpm 750 --cylinders 6 \
	    --plots $(DEMO_DIR)/plots --csv $(DEMO_DIR)/v6-diesel-frf.csv | tee $(DEMO_DIR)/v6-diesel-frf.txt
	$(VENV)/bin/engsim animate --example v6-diesel --mode all -o $(DEMO_DIR)/modes
	$(VENV)/bin/engsim report --example v6-diesel -o $(DEMO_DIR)/report.html --idle-rpm 750 --cylinders 6 \
	    --verify --videos --webm --design engsim/examples/v6-diesel/design.toml
	$(VENV)/bin/engsim transient --example i4-lanchester --event engsim/examples/i4-lanchester/run-up.toml \
	    -o $(DEMO_DIR)/run-up --video --slow-motion 1 --exaggeration 10
	$(VENV)/bin/engsim solve --example v6-diesel-cradle | tee $(DEMO_DIR)/v6-diesel-cradle-report.txt
	$(VENV)/bin/engsim solve --example v6-diesel-vehicle | tee $(DEMO_DIR)/v6-diesel-vehicle-report.txt
	$(VENV)/bin/engsim frf --example v6-diesel-vehicle --idle-rpm 750 --cylinders 6 --plots $(DEMO_DIR)/plots-vehicle-idle \
	    | tee $(DEMO_DIR)/v6-diesel-vehicle-idle.txt
	$(VENV)/bin/engsim frf --example v6-diesel-vehicle --excite base:tyre_fl --excite base:tyre_fr --units mm \
	    --plots $(DEMO_DIR)/plots-vehicle-road | tee $(DEMO_DIR)/v6-diesel-vehicle-road.txt
	$(VENV)/bin/engsim picture --example v6-diesel-vehicle --mode 6 -o $(DEMO_DIR)/v6-diesel-vehicle-mode6.png
	$(VENV)/bin/engsim verify --example v6-diesel-vehicle --frf --excite base:tyre_fl | tee $(DEMO_DIR)/v6-diesel-vehicle-verify.txt
	$(VENV)/bin/engsim verify --example v6-diesel-cradle | tee $(DEMO_DIR)/v6-diesel-cradle-verify.txt
	$(VENV)/bin/engsim picture --example v6-diesel-cradle --mode 7 -o $(DEMO_DIR)/v6-diesel-cradle-mode7.png
	$(VENV)/bin/engsim static --example v6-diesel-loaded | tee $(DEMO_DIR)/v6-diesel-loaded-static.txt
	$(VENV)/bin/engsim static --example v6-diesel-loaded --json -o $(DEMO_DIR)/v6-diesel-loaded-static.json
	$(VENV)/bin/engsim verify --example v6-diesel-loaded --case wot-first-gear | tee $(DEMO_DIR)/v6-diesel-loaded-verify-wot.txt
	$(VENV)/bin/engsim transient --example v6-diesel-loaded --event engsim/examples/v6-diesel-loaded/tip-in.toml \
	    -o $(DEMO_DIR)/tip-in --video
	$(VENV)/bin/engsim report --example v6-diesel-loaded --case wot-first-gear -o $(DEMO_DIR)/report-wot.html \
	    --include $(DEMO_DIR)/v6-diesel-loaded-static.json --include $(DEMO_DIR)/tip-in/tip-in-summary.json
	$(VENV)/bin/engsim calibrate --example v6-diesel --measured engsim/examples/v6-diesel/measured.toml \
	    -o $(DEMO_DIR)/v6-diesel-calibrated.toml | tee $(DEMO_DIR)/v6-diesel-calibration.txt
	$(VENV)/bin/engsim solve --example v6-diesel-sae --units mm | tee $(DEMO_DIR)/v6-diesel-sae-report-mm.txt
	$(VENV)/bin/engsim dynamic-stiffness --example v6-diesel-hydro --mount mount1 -o $(DEMO_DIR)/v6-diesel-hydro-mount1-k.png \
	    | tee $(DEMO_DIR)/v6-diesel-hydro-mount1-k.txt
	$(VENV)/bin/engsim frf --example v6-diesel-hydro --fmin 1 --fmax 50 --plots $(DEMO_DIR)/plots-hydro \
	    | tee $(DEMO_DIR)/v6-diesel-hydro-frf.txt
	$(VENV)/bin/engsim verify --example v6-diesel-hydro --frf | tee $(DEMO_DIR)/v6-diesel-hydro-verify-frf.txt
	$(VENV)/bin/engsim fit-mount engsim/examples/v6-diesel-hydro/mount2-compression.csv --model hydraulic \
	    | tee $(DEMO_DIR)/mount2-compression-fit.txt
	@echo "six mode MP4s (and all-modes.mp4) written to $(DEMO_DIR)/modes/"
	@echo "the design report (one self-contained HTML page): $(DEMO_DIR)/report.html; at wide-open throttle: $(DEMO_DIR)/report-wot.html"
	@echo "the tip-in transient (histories, plots, MP4): $(DEMO_DIR)/tip-in/"
	@echo "demo output written to $(DEMO_DIR)/"

# the suite on every core (pytest-xdist; a module's tests stay on one worker, so that its fixtures, such as a
# server or a browser, start once); PYTEST_WORKERS=1 runs it in one process
PYTEST_WORKERS ?= auto
PYTEST_PAR := -n $(PYTEST_WORKERS) --dist loadscope

test: system-deps venv
	$(PY) -m pytest -q $(PYTEST_PAR)

# the documentation site (MkDocs, mkdocs.yml): offline, warnings as errors, into site/; its examples are run
# by tests/test_docs.py (make test)
docs: venv
	NO_MKDOCS_2_WARNING=1 $(PY) -m mkdocs build --strict --quiet
	@echo "wrote site/index.html"

test-fast: venv
	$(PY) -m pytest -q $(PYTEST_PAR) -m "not slow"

# Compatibility: every test marked `compat` (tests/conftest.py: those that build, step or render a MuJoCo
# model, and the CLI smoke tests) on the lowest supported versions, then on the newest published today.
test-compat: test-compat-lowest test-compat-newest

$(VENV_LOWEST)/.installed: $(LOWEST) pyproject.toml
	rm -rf $(VENV_LOWEST)
	$(PYTHON) -m venv $(VENV_LOWEST)
	$(VENV_LOWEST)/bin/python -m pip install -q -r $(LOWEST)
	$(VENV_LOWEST)/bin/python -m pip install -q --no-deps -e .
	touch $@

test-compat-lowest: system-deps $(VENV_LOWEST)/.installed
	$(VENV_LOWEST)/bin/python -m engsim.versions
	$(VENV_LOWEST)/bin/python -m pytest -q $(PYTEST_PAR) -m compat

# always a fresh virtualenv: the newest release of everything, as `pip install engsim` gives a user today
test-compat-newest: system-deps
	rm -rf $(VENV_NEWEST)
	$(PYTHON) -m venv $(VENV_NEWEST)
	$(VENV_NEWEST)/bin/python -m pip install -q --upgrade -e ".[$(EXTRAS)]"
	$(VENV_NEWEST)/bin/python -m engsim.versions
	$(VENV_NEWEST)/bin/python -m pytest -q $(PYTEST_PAR) -m compat

# Refresh the locks on purpose: the newest versions of today into requirements/lock.txt, the lowest that
# pyproject.toml allows (its floors; their dependencies newest) into requirements/lowest.txt.  Then run
# `make test test-compat`: a refreshed lock lands only with the whole suite green on it.
$(TOOLS)/bin/uv:
	$(PYTHON) -m venv $(TOOLS)
	$(TOOLS)/bin/python -m pip install -q "uv==$(UV_VERSION)"

lock: $(TOOLS)/bin/uv
	$(TOOLS)/bin/uv pip compile pyproject.toml --all-extras \
	    --python-version 3.11 --upgrade --custom-compile-command "make lock" -q -o $(LOCK)
	$(TOOLS)/bin/uv pip compile pyproject.toml --all-extras \
	    --python-version 3.11 --resolution lowest-direct --upgrade --custom-compile-command "make lock" -q -o $(LOWEST)
	@echo "wrote $(LOCK) and $(LOWEST)"

bench: venv
	$(PY) benchmarks/bench_linear.py
	$(PY) benchmarks/bench_verify.py
	$(PY) benchmarks/bench_render.py
	$(PY) benchmarks/bench_optimize.py
	$(PY) benchmarks/bench_mounts.py
	$(PY) benchmarks/bench_batch.py
	$(PY) benchmarks/bench_static.py
	$(PY) benchmarks/bench_transient.py

clean:
	rm -rf $(VENV) $(VENV_LOWEST) $(VENV_NEWEST) $(TOOLS) $(DEMO_DIR) .pytest_cache site

# regenerate the shipped MuJoCo models of the bundled example (tests fail when they are stale)
mjcf-models: venv
	$(PY) mjcf/generate.py
