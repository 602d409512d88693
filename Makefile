# biped_control: one command each to set up, run the demo, test and benchmark.
#
#   make demo    the pipeline on the paper's sweep, recorded, and its report (creates .venv)
#   make test    the test suite (creates .venv first if needed)
#   make test-quick   the pure units, test/unit: no DDS, no pipeline processes (under a minute)
#   make bench   every bench/bench_*.py and bench/stress_lockstep.py with --quick (BENCH_ARGS=...)
#   make study   a parameter study on Ray: the paper's mismatch x disturbance grid (STUDY_SPEC=...)
#   make floating   the floating biped's sway and squat in process: figures, report, videos
#   make venv    create or refresh .venv: Python 3.12, pinned requirements, editable package
#   make readme  the README's pictures remade from fresh runs: the demo's and the floating sway's
#   make readme-figures   docs/figures/ (figs. 8-12 ...) from the newest demo run
#   make readme-motion   docs/figures/motion.gif and robot.png from the newest demo run
#   make readme-floating   docs/figures/floating_sway.gif and its ZMP figure (make floating)
#   make readme-views   docs/figures/ screenshots of motion.html (both bases) and the live view
#   make clean   remove .venv and build artefacts (runs/ is kept)
#
# Python 3.12 is found by tools/find_python312.sh (override: make venv PYTHON=/path/to/python3.12).

.DEFAULT_GOAL := help
MAKEFLAGS += --no-builtin-rules
.SUFFIXES:

VENV := .venv
VENV_PY := $(VENV)/bin/python
# Stamps live inside the venv, so removing .venv resets them.
REQ_STAMP := $(VENV)/.requirements.stamp
PKG_STAMP := $(VENV)/.package.stamp
IFACES_STAMP := $(VENV)/.interfaces.stamp
# The editable install maps each top-level package found at install time, so it is redone when
# the package metadata changes or when the set of package directories (those with an
# __init__.py) changes. That set is kept in PKG_DIRS_FILE, rewritten only when it differs.
# (Editing modules needs no reinstall; data_files such as config/ are not installed into .venv.)
PKG_DIRS := $(sort $(patsubst %/__init__.py,%,$(wildcard */__init__.py)))
PKG_DIRS_FILE := $(VENV)/.package-dirs
$(shell [ -d $(VENV) ] && [ "$$(cat $(PKG_DIRS_FILE) 2>/dev/null)" != "$(PKG_DIRS)" ] \
	&& echo "$(PKG_DIRS)" > $(PKG_DIRS_FILE))
PKG_INPUTS := setup.py setup.cfg package.xml $(wildcard $(PKG_DIRS_FILE))

# Run from / after the editable install: the package must not depend on the current directory.
export CHECK_IMPORT := import importlib.util as u, sys; sys.exit(u.find_spec('biped_control') is None)

# The real ROS 2 Jazzy command-line tools (ros2 run/topic/param/launch), for the tests that
# drive the package as a ROS user would. PyPI has no wheels of them; where their sources are
# beside this checkout they are installed into .venv for the tests (see ROS2_TOOLS), and the
# tests that need them skip, saying why, where they are absent.
ROS2_TOOLS ?= ../shared/ros2-jazzy-tools
ROS2_STAMP := $(VENV)/.ros2-tools.stamp

# Per-test limit [s] (pytest-timeout).
TEST_TIMEOUT ?= 600
PYTEST_ARGS ?=
DEMO_ARGS ?=
BENCH_ARGS ?= --quick

# DDS never leaves this machine, and each run gets a domain of its own (1..101, derived from
# the PID of this make) so that runs side by side do not hear each other. Values set by the
# caller win.
ROS_AUTOMATIC_DISCOVERY_RANGE ?= LOCALHOST
ifndef ROS_DOMAIN_ID
ROS_DOMAIN_ID := $(shell echo $$(( $$$$ % 101 + 1 )))
endif
RMW_IMPLEMENTATION ?= rmw_fastrtps_cpp
export ROS_AUTOMATIC_DISCOVERY_RANGE ROS_DOMAIN_ID RMW_IMPLEMENTATION

.PHONY: help venv demo test test-quick bench study floating clean ros2-tools readme-motion \
	readme-floating readme readme-figures readme-views

help:
	@sed -n 's/^#   make /  make /p' $(firstword $(MAKEFILE_LIST))

venv: $(PKG_STAMP) $(IFACES_STAMP)

# (Re)create the venv when it is missing or not Python 3.12, then install the pins.
$(REQ_STAMP): requirements.txt
	@set -e; \
	if ! $(VENV_PY) -c 'import sys; sys.exit(sys.version_info[:2] != (3, 12))' 2>/dev/null; \
	then \
		py=$$(PYTHON="$(PYTHON)" sh tools/find_python312.sh) || exit 1; \
		echo "Creating $(VENV) with $$py"; \
		rm -rf $(VENV); \
		"$$py" -m venv $(VENV); \
	fi; \
	rm -f $(REQ_STAMP) $(PKG_STAMP); \
	echo "Installing pinned requirements into $(VENV)"; \
	$(VENV_PY) -m pip install -q -r requirements.txt; \
	touch $@

# Editable install: console scripts in .venv/bin, `import biped_control` from any directory.
$(PKG_STAMP): $(REQ_STAMP) $(PKG_INPUTS)
	@set -e; \
	rm -f $@; \
	echo "Installing biped_control (editable) into $(VENV)"; \
	$(VENV_PY) -m pip install -q --no-deps --no-build-isolation --use-pep517 -e .; \
	if [ -f biped_control/__init__.py ]; then \
		(cd / && $(abspath $(VENV_PY)) -c "$$CHECK_IMPORT") || { \
			echo "error: biped_control is not importable outside the repository" >&2; \
			exit 1; }; \
	fi; \
	echo "$(PKG_DIRS)" > $(PKG_DIRS_FILE); \
	touch $@

# Removed with .venv when the venv is recreated; the package stamp is then remade anyway.
$(PKG_DIRS_FILE): ;

# tf2_msgs and control_msgs have no wheel: generated from interfaces/ into .venv (CMake and a
# C/C++ compiler; about a minute the first time), redone when the pins or the definitions change.
IFACES_INPUTS := tools/build_interfaces.sh $(wildcard interfaces/*/package.xml \
	interfaces/*/CMakeLists.txt interfaces/*/msg/*.msg interfaces/*/action/*.action)
$(IFACES_STAMP): $(REQ_STAMP) $(IFACES_INPUTS)
	@rm -f $@
	@sh tools/build_interfaces.sh $(VENV)
	@touch $@

# The ROS pipeline on the paper's sweep (three nodes, recorded), then the report made from
# the bag (figs. 8-12, workspace, static torques, the disturbance study) and its tables.
# DEMO_ARGS go to biped_launch (e.g. DEMO_ARGS="-p mode:=realtime"). DEMO_REPORT_ARGS go to
# biped_report: by default the run is also replayed (motion.mp4 and robot.png rendered by MuJoCo
# offscreen, motion.html for a browser); DEMO_REPORT_ARGS=--animation skips the video.
DEMO_DURATION ?= 6.0
DEMO_REPORT_ARGS ?= --video --animation
demo: venv
	@set -e; run=runs/$$(date +%Y%m%d-%H%M%S); \
	echo "Running the pipeline for $(DEMO_DURATION) s of sim time, recording into $$run/bag"; \
	$(VENV)/bin/biped_launch --duration $(DEMO_DURATION) --record $$run/bag --quiet $(DEMO_ARGS); \
	echo "Writing the report into $$run"; \
	$(VENV)/bin/biped_report $$run/bag -o $$run --workspace --study $(DEMO_REPORT_ARGS); \
	echo "Report: $$run/report.md"

# A parameter study of the closed loop on a local Ray (every core): by default the paper's
# mismatch x disturbance grid, PD and PID (286 trials). Results, study.md and figures land in
# runs/study-<timestamp>/. STUDY_ARGS go to biped_study (e.g. STUDY_ARGS="--workers 1").
STUDY_SPEC ?= config/studies/paper_grid.yaml
STUDY_ARGS ?=
study: venv
	@set -e; run=runs/study-$$(date +%Y%m%d-%H%M%S); \
	$(VENV)/bin/biped_study $(STUDY_SPEC) -o $$run $(STUDY_ARGS); \
	echo "Study: $$run/study.md"

# The floating biped (MuJoCo + whole-body QP controller, in process, no ROS): the sway and the
# squat, each with summary.json, floating.md, figures and motion.mp4 in
# runs/floating-<timestamp>/<motion>/. FLOATING_ARGS go to biped_floating (e.g. --find-push).
FLOATING_ARGS ?=
floating: venv
	@set -e; run=runs/floating-$$(date +%Y%m%d-%H%M%S); \
	for motion in sway squat; do \
		$(VENV)/bin/biped_floating $$motion -o $$run/$$motion --video $(FLOATING_ARGS); \
	done; \
	echo "Reports: $$run/sway/floating.md $$run/squat/floating.md"

# Every picture of the README from fresh runs, into runs/readme-<timestamp>/: the demo (its
# report's figures, video and still) and the floating sway with its video, then the tools that
# copy them into docs/figures/ (and draw the robots of example-robot-data by their meshes) (test/tools/test_readme_images.py checks that they match), the
# last one screenshotting both runs' motion.html and the live view of a run it starts itself
# (headless Chromium; test/tools/test_readme_views.py checks what they show).
readme: venv
	@set -e; run=runs/readme-$$(date +%Y%m%d-%H%M%S); \
	$(VENV)/bin/biped_launch --duration $(DEMO_DURATION) --record $$run/bag --quiet; \
	$(VENV)/bin/biped_report $$run/bag -o $$run --workspace --study --video --animation; \
	$(VENV)/bin/biped_floating sway -o $$run/sway --video; \
	$(VENV_PY) tools/readme_figures.py $$run; \
	$(VENV_PY) tools/readme_motion.py $$run; \
	$(VENV_PY) tools/readme_floating.py $$run/sway; \
	$(VENV_PY) tools/readme_robots.py; \
	$(VENV_PY) tools/readme_views.py $$run $$run/sway

# The README's figures (figs. 8-12, workspace, study, frames ...) from a demo run:
# RUN=runs/<timestamp>, by default the newest one with a report.md.
RUN ?=
readme-figures: venv
	@set -e; run="$(RUN)"; \
	if [ -z "$$run" ]; then \
		run=$$(ls -d runs/*/report.md 2>/dev/null | sort | tail -n 1 | xargs -r dirname); \
	fi; \
	[ -n "$$run" ] || { echo "no run with a report.md in runs/: make demo first" >&2; exit 1; }; \
	$(VENV_PY) tools/readme_figures.py "$$run"

# The README's GIF of the sweep and still of the robot from a demo run: RUN=runs/<timestamp>,
# by default the newest run with a motion.mp4.
readme-motion: venv
	@set -e; run="$(RUN)"; \
	if [ -z "$$run" ]; then \
		run=$$(ls -d runs/*/motion.mp4 2>/dev/null | sort | tail -n 1 | xargs -r dirname); \
	fi; \
	[ -n "$$run" ] || { echo "no run with a motion.mp4 in runs/: make demo first" >&2; exit 1; }; \
	$(VENV_PY) tools/readme_motion.py "$$run"

# The README's GIF and ZMP figure of the floating sway: FLOATING_RUN=runs/floating-<ts>/sway, by
# default the newest one with a motion.mp4.
FLOATING_RUN ?=
readme-floating: venv
	@set -e; run="$(FLOATING_RUN)"; \
	if [ -z "$$run" ]; then \
		run=$$(ls -d runs/floating-*/sway/motion.mp4 2>/dev/null | sort | tail -n 1 \
			| xargs -r dirname); \
	fi; \
	[ -n "$$run" ] || { echo "no floating sway with a motion.mp4 in runs/: make floating first" >&2; \
		exit 1; }; \
	$(VENV_PY) tools/readme_floating.py "$$run"

# The README's screenshots of the browser views: motion.html of a demo run (RUN=runs/<ts>, by
# default the newest fixed-base one: with a motion.html and the DH frames' frames.png) and of a
# floating sway (FLOATING_RUN, by default the newest of make floating), and the live view of a
# run started for it (headless Chromium).
readme-views: venv
	@set -e; run="$(RUN)"; sway="$(FLOATING_RUN)"; \
	if [ -z "$$run" ]; then \
		run=$$(for d in $$(ls -d runs/[0-9]*/ 2>/dev/null | sort -r); do \
			[ -f $$d/motion.html ] && [ -f $$d/frames.png ] && { echo $${d%/}; break; }; \
		done; true); \
	fi; \
	if [ -z "$$sway" ]; then \
		sway=$$(ls -d runs/floating-*/sway/motion.html 2>/dev/null | sort | tail -n 1 \
			| xargs -r dirname); \
	fi; \
	[ -n "$$run" ] || { echo "no fixed-base run with a motion.html in runs/: make demo first" \
		>&2; exit 1; }; \
	[ -n "$$sway" ] || { echo "no floating sway with a motion.html in runs/: make floating first" \
		>&2; exit 1; }; \
	$(VENV_PY) tools/readme_views.py "$$run" "$$sway"

# Install the real ROS 2 tools into .venv where their sources are present (once per venv).
ros2-tools: venv
	@set -e; \
	if [ -f $(ROS2_STAMP) ]; then exit 0; fi; \
	if [ -f "$(ROS2_TOOLS)/install.sh" ]; then \
		echo "Installing the ROS 2 Jazzy command-line tools from $(ROS2_TOOLS) into $(VENV)"; \
		sh "$(ROS2_TOOLS)/install.sh" $(VENV) && touch $(ROS2_STAMP); \
	else \
		echo "No ROS 2 command-line tools at $(ROS2_TOOLS): the tests that need them skip"; \
	fi

# Two passes: the tests on TEST_WORKERS pytest-xdist workers (a test file stays on one worker,
# so its module fixtures run once; each worker's nodes get a DDS domain of their own, see
# test/conftest.py), then the `serial` ones (wall-clock deadlines, kills, rates) alone. Both
# passes run; either failing fails the target (a pass that selects no test is no failure).
TEST_WORKERS ?= 2
test: venv ros2-tools
	@echo "ROS_DOMAIN_ID=$(ROS_DOMAIN_ID) ROS_AUTOMATIC_DISCOVERY_RANGE=$(ROS_AUTOMATIC_DISCOVERY_RANGE)"
	@status=0; \
	echo "== pass 1 of 2: the tests that may share the machine, on $(TEST_WORKERS) workers"; \
	$(VENV_PY) -m pytest test/ -q -m 'not serial' -n $(TEST_WORKERS) --dist loadfile \
		--timeout=$(TEST_TIMEOUT) --durations=25 $(PYTEST_ARGS) || [ $$? = 5 ] || status=1; \
	echo "== pass 2 of 2: the serial tests, alone"; \
	$(VENV_PY) -m pytest test/ -q -m serial --timeout=$(TEST_TIMEOUT) --durations=10 \
		$(PYTEST_ARGS) || [ $$? = 5 ] || status=1; \
	exit $$status

# The pure units (test/unit, marker `unit`): no DDS, no process of the pipeline, no ros2 tools.
test-quick: venv
	$(VENV_PY) -m pytest test/unit -q -m unit --timeout=$(TEST_TIMEOUT) $(PYTEST_ARGS)

bench: venv
	@set -e; found=0; \
	for f in bench/bench_*.py bench/stress_lockstep.py; do \
		[ -e "$$f" ] || continue; \
		found=1; \
		echo "== $$f $(BENCH_ARGS)"; \
		$(VENV_PY) "$$f" $(BENCH_ARGS); \
	done; \
	[ $$found = 1 ] || echo "no bench/bench_*.py scripts yet"

clean:
	rm -rf $(VENV) build install log .pytest_cache *.egg-info
	find . -path ./.git -prune -o -name __pycache__ -type d -prune -exec rm -rf {} +
