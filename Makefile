# vbi_twin: set-up, run, test, benchmark and lint in a local virtual environment (.venv).
#
# A fresh machine needs only Python 3.11+ with venv: `make run` or `make test` installs the rest
# (the ROS 2 Jazzy wheels from PyPI included). No system ROS is used or needed.

PYTHON ?= python3
VENV := .venv
VENV_ABS := $(CURDIR)/$(VENV)
VPY := $(VENV)/bin/python
STAMP := $(VENV)/.stamp
CONFIG ?= config/la_son_tuy_loan.yaml
PY_SOURCES := vbi_twin tests benchmarks

# Every process started from here keeps DDS discovery on this machine (Fast DDS otherwise
# multicasts off it). Only the make command line can widen it, never the environment by accident:
# `make run ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET`. Processes find the venv's ROS packages through
# ament_index (the pip wheels do not set AMENT_PREFIX_PATH; a prefix already set, e.g. a sourced
# workspace, is kept behind ours).
export ROS_AUTOMATIC_DISCOVERY_RANGE := LOCALHOST
export AMENT_PREFIX_PATH := $(VENV_ABS)$(if $(AMENT_PREFIX_PATH),:$(AMENT_PREFIX_PATH))
export NUMBA_CACHE_DIR := $(VENV_ABS)/numba_cache
export PIP_DISABLE_PIP_VERSION_CHECK := 1
# Python keeps the compiled bytecode of the package and of the tests (pytest's rewritten
# assertions) under __pycache__, so that the hundreds of processes a test run starts (nodes,
# CLI runs, xdist workers) do not compile every module again: an environment that turns the
# bytecode cache off (PYTHONDONTWRITEBYTECODE) would cost each of them a few tenths of a second.
export PYTHONDONTWRITEBYTECODE :=

.PHONY: all venv kernels js sysdeps run test test-fast bench lint clean

all: test

venv: $(STAMP)

# Re-run only when the packaging files change (setup.cfg holds only the linters', pytest's and
# colcon's settings, which pip does not read). setuptools' editable install skips data_files, so
# the ament index marker, package.xml, config/ and launch/ are linked into
# .venv/share by hand, as `colcon build --symlink-install` would: `ros2`-style lookups through
# ament_index_python.get_package_share_directory('vbi_twin') then work from the venv.
$(STAMP): setup.py package.xml
	@test -x $(VPY) || $(PYTHON) -m venv $(VENV)
	$(VPY) -m pip install --quiet --upgrade pip
	$(VPY) -m pip install --quiet -e '.[ros,viz,study,test,bench,foxglove]'
	mkdir -p $(VENV)/share/ament_index/resource_index/packages $(VENV)/share/vbi_twin
	ln -sfn $(CURDIR)/resource/vbi_twin \
		$(VENV)/share/ament_index/resource_index/packages/vbi_twin
	ln -sfn $(CURDIR)/package.xml $(VENV)/share/vbi_twin/package.xml
	ln -sfn $(CURDIR)/config $(VENV)/share/vbi_twin/config
	if [ -d launch ]; then ln -sfn $(CURDIR)/launch $(VENV)/share/vbi_twin/launch; fi
	$(VPY) -c "import rclpy, numpy, scipy, yaml, numba, vbi_twin; print('venv ready')"
	touch $@

# numba compiles the engine's kernels into NUMBA_CACHE_DIR once, after an install or a change
# of the sources (a minute or two of one core): every coupling's loop, the steppers of the
# nodes, the batched loop, wheels on tyres and tensionless slabs. Later processes load them in
# about a second, so that no run, node or test compiles them again.
KERNELS_STAMP := $(VENV)/.kernels
kernels: $(KERNELS_STAMP)

$(KERNELS_STAMP): $(STAMP) $(shell find vbi_twin -name '*.py')
	$(VPY) -c "from vbi_twin.study.warm import warm_up; \
		print(f'kernels ready in {warm_up(distress=True):.1f} s')"
	touch $@

# The main job: the case study as live ROS 2 nodes (bridge, truck, monitor) in lockstep.
run: venv kernels
	$(VENV)/bin/vbi-twin launch --config $(CONFIG)

# The unit tier runs in UNIT_JOBS processes (pytest-xdist; `auto`: one per core, 0: in pytest's
# own process), each test file whole in one of them so that a module's fixtures are built once.
# The integration tier runs one test at a time: its launches time their own processes.
UNIT_JOBS ?= auto
UNIT := -m unit -n $(UNIT_JOBS) --dist loadfile

# Two tiers (markers assigned in tests/conftest.py; every test is in exactly one): the unit tier
# first, for fast feedback, then the integration tier (node launches, a live DDS graph, Dask,
# OpenSees, the rerun viewer, the linters, child processes, whole studies and long runs). Both
# run even if the first fails. pytest exits 5
# when a tier selects no test: not a failure of that tier, but a run in which neither tier ran
# a test fails.
test: venv kernels js sysdeps
	@unit=0; integration=0; \
	$(VPY) -m pytest -q $(UNIT) tests || unit=$$?; \
	$(VPY) -m pytest -q -m integration tests || integration=$$?; \
	echo "make test: unit tier exit $$unit, integration tier exit $$integration"; \
	case "$$unit,$$integration" in \
		0,0|0,5|5,0) exit 0;; \
		5,5) echo 'make test: no test ran'; exit 1;; \
		*) exit 1;; \
	esac

# The unit tier alone: no ROS processes, no child processes, no Dask, OpenSees or viewer.
test-fast: venv kernels js
	$(VPY) -m pytest -q $(UNIT) tests

# Debian packages some tests need: libblas3 (OpenSeesPy imports it; the benchmark's reference
# solver) and the Vulkan software driver for the headless rerun-viewer screenshot. Installed
# when missing and we are root (CI is); otherwise the list is printed and those tests skip.
SYS_PKGS := libblas3 mesa-vulkan-drivers libvulkan1
sysdeps:
	@missing=""; for p in $(SYS_PKGS); do dpkg -s $$p >/dev/null 2>&1 || missing="$$missing $$p"; done; \
	if [ -n "$$missing" ]; then \
		if [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null; then \
			echo "installing$$missing"; \
			apt-get install -y -q $$missing >/dev/null || \
				{ apt-get update -q >/dev/null && apt-get install -y -q $$missing >/dev/null; }; \
		else echo "missing Debian packages:$$missing (tests that need them will skip)"; fi; \
	fi

# The independent MCAP reader of the tests (Foxglove's @mcap/core and ROS 2 CDR libraries under
# Node.js, tests/js). Cheap (a few MB, seconds); without npm the test that needs it is skipped.
JS_STAMP := tests/js/node_modules/.stamp
js: $(JS_STAMP)

$(JS_STAMP): tests/js/package.json
	@if command -v npm >/dev/null 2>&1; then \
		npm install --prefix tests/js --no-audit --no-fund --loglevel=error && touch $@; \
	else \
		echo 'npm not found: the Node.js MCAP cross-check will be skipped'; \
	fi

bench: venv kernels sysdeps
	$(VPY) benchmarks/run_all.py

# Both checkers run, so one report shows every finding; the target fails if either found one.
lint: venv
	@status=0; \
	$(VPY) -m flake8 $(PY_SOURCES) || status=1; \
	$(VPY) -m pydocstyle $(PY_SOURCES) || status=1; \
	exit $$status

clean:
	rm -rf $(VENV) build install log out .pytest_cache .benchmarks *.egg-info tests/js/node_modules
	find . -name __pycache__ -type d -prune -exec rm -rf {} +
	find . \( -name '*.nbi' -o -name '*.nbc' \) -delete
