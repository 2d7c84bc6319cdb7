# The suite's two commands (README): `make demo` and `make test`. Both set up first.
SHELL := /bin/bash
.DEFAULT_GOAL := help
ENV := source env.sh &&
# The pure cores (numpy/scipy, no rclpy) are type-checked; nodes and tools are linted.
EST := src/needle_force_estimator/needle_force_estimator
SIM := src/needle_robot_sim/needle_robot_sim
COMMON := src/needle_common/needle_common
CORES := $(wildcard $(EST)/core/*.py) $(wildcard $(EST)/compiled/*.py) \
	$(wildcard $(EST)/codec/*.py) $(addprefix $(EST)/offline/,whole_bag.py workflow.py tissue_search.py) \
	$(addprefix $(EST)/identify/,fit.py recording.py report.py report_text.py workflow.py) \
	$(addprefix $(EST)/rerun/,views.py columns.py style.py tissue.py analytics.py entities.py \
	blueprint.py plots.py robot.py) \
	$(addprefix $(COMMON)/,params.py param_files.py input_monitor.py robot_geometry.py command_line.py) \
	$(wildcard $(EST)/control/*.py) \
	$(addprefix $(SIM)/,kinematics.py tissue.py robot.py profiles.py sim_config.py sim_kernel.py simulator.py \
	commands.py sim_arrays.py)

.PHONY: help setup build demo test test-under-load lint unit integration bench screenshots clean

help:
	@echo "make demo   - set up (venv, ROS 2 wheels, colcon build) and run the demo pipeline"
	@echo "make test   - set up, lint, and run all unit and integration tests"
	@echo "make test-under-load - make test with one core kept busy by another process"
	@echo "make bench  - run the benchmark scripts under benchmarks/"
	@echo "make screenshots - Rerun views of the newest demo bag -> docs/rerun/*.png (Xvfb)"
	@echo "make clean  - remove build/, install/, log/ (keeps .venv)"

setup:
	@bash tools/setup.sh

build: setup

demo: setup
	@$(ENV) python tools/demo.py

lint: setup
	@$(ENV) ruff check --quiet src tests benchmarks tools/demo.py tools/make_reference_bags.py \
		tools/under_load.py tools/rerun_screenshots.py tools/gen_param_docs.py
	@$(ENV) mypy --no-error-summary $(CORES)

test: lint
	@$(ENV) python -m pytest

test-under-load: lint
	@$(ENV) python tools/under_load.py python -m pytest

bench: setup
	@$(ENV) for b in benchmarks/bench_*.py; do echo "== $$b"; python "$$b" || exit 1; done

screenshots: setup
	@$(ENV) python tools/rerun_screenshots.py

clean:
	rm -rf build install log
