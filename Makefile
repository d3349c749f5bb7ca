# The two commands of the README: `make demo` (the main job on the default scene and plan) and `make test`.
# Both run `make setup` first, which is idempotent (seconds when nothing changed).
SHELL := /bin/bash
.DEFAULT_GOAL := help
RUN := source env.sh &&

.PHONY: help setup data demo test bench clean

help:
	@echo "make setup  - create .venv, install pinned ROS 2 wheels + deps, build ros_ws (idempotent)"
	@echo "make demo   - run the default scene and plan end to end; prints where the bag and video went"
	@echo "make test   - run the test suite"
	@echo "make data   - data preparation: reference motions (imported + synthesised), furniture library"
	@echo "make bench  - run the benchmarks (figures as ratios against a baseline measured in the same run)"

setup:
	@bash tools/setup.sh

data: setup
	@$(RUN) python -m interscene_core.motion.prepare --data-dir data && \
	  python -m interscene_core.furniture_lib.prepare --data-dir data

demo: setup
	@$(RUN) ros2 run interscene_scheduler plan --mode lockstep

test: setup
	@$(RUN) python -m pytest tests -q

bench: setup
	@$(RUN) for b in bench/bench_*.py; do echo "== $$b"; python "$$b" || exit 1; done

clean:
	rm -rf ros_ws/build ros_ws/install ros_ws/log ros_ws/underlay
