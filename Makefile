# pneumatic_arc: `make demo` runs the main job, `make test` the checks. Both run `make setup` first.
SHELL := /bin/bash
PYTHON ?= python3.11
VENV := $(CURDIR)/.venv
PY := $(VENV)/bin/python
DEPS_STAMP := $(VENV)/.deps-stamp
BUILD_STAMP := install/.build-stamp
ROS_ENV := AMENT_PREFIX_PATH=$(VENV) CMAKE_PREFIX_PATH=$(VENV) PATH=$(VENV)/bin:$$PATH
SOURCES := $(shell find msg_defs pneumatic_arc plant_sim config launch resource -type f \
             -not -path '*/__pycache__/*' -not -name '*.pyc' 2>/dev/null) package.xml setup.py setup.cfg
RUN := source ./env.sh >/dev/null &&

.PHONY: setup demo test lint unit docs docs-figures firmware firmware-analyze firmware-aims bench loop-budget robustness motion-plants kalman-input tuning-procedure spool-play noise-floor peaks seed-spread play-decision aim-bounds footprint soak clean
setup: $(BUILD_STAMP)
	@echo "setup: up to date (.venv and install/ match requirements.txt and the sources)"

$(DEPS_STAMP): requirements.txt tools/fix_wheel_cmake.py
	@test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade 'pip>=24'
	$(PY) -m pip install --quiet -r requirements.txt
	$(PY) tools/fix_wheel_cmake.py
	@touch $(VENV)/COLCON_IGNORE
	@touch $@

$(BUILD_STAMP): $(DEPS_STAMP) $(SOURCES)
	$(ROS_ENV) colcon --log-base build/log build --base-paths . msg_defs \
	    --cmake-args -DPython3_EXECUTABLE=$(PY) -DBUILD_TESTING=OFF
	@# the installed copy's kernels and the checkout's (numba caches by file path), side by side on two cores
	$(RUN) { python tools/warm_compile_cache.py & installed=$$!; \
	    PYTHONPATH=$(CURDIR):$$PYTHONPATH python tools/warm_compile_cache.py & checkout=$$!; \
	    wait $$installed && wait $$checkout; }
	@touch $@

demo: setup
	$(RUN) python -m pneumatic_arc.cli demo

lint: setup
	$(RUN) ruff check . && mypy

unit: setup
	$(RUN) python -m pytest -q -n $(TEST_WORKERS) -m "not slow and not serial" && python -m pytest -q -m "not slow and serial"

# the suite in two parts: what does not time itself against the wall clock on TEST_WORKERS processes, then
# the tests marked serial (real-time sessions, links, timeouts) alone, so that no other test loads the CPU
TEST_WORKERS ?= 2
test: setup firmware
	$(RUN) ruff check . && mypy && $(SPHINX) && { \
	    python -m pytest -q -n $(TEST_WORKERS) -m "not serial" --durations=20; side_by_side=$$?; \
	    python -m pytest -q -m serial --durations=10; alone=$$?; \
	    test $$side_by_side -eq 0 -a $$alone -eq 0; }

# the docs: Sphinx with MyST, warnings (a missing page, a broken link or anchor) as errors
SPHINX := sphinx-build -W --keep-going -n -q -b html docs build/docs
docs: setup
	$(RUN) $(SPHINX)
	@echo "docs: build/docs/index.html"

# the docs' tables of figures, re-measured by the commands that print them (tools/docs_figures.py)
docs-figures: setup
	$(RUN) python tools/docs_figures.py

# the reference rig target in C (firmware/README.md), built with the system C compiler into build/firmware:
# parc-target (the POSIX port with the in-memory rig), bare-loop (the lateness measuring stick) and
# libparc.so (the core, the in-memory rig and a test harness, for test/test_firmware.py through ctypes)
FW := firmware
FW_BUILD := build/firmware
FW_CC ?= cc
FW_WARNINGS := -std=c99 -Wall -Wextra -Werror -pedantic -Wshadow -Wconversion -Wno-sign-conversion
FW_CFLAGS := $(FW_WARNINGS) -O2 -g -I$(FW)/core -I$(FW)/sim -I$(FW)/posix
FW_CORE := $(wildcard $(FW)/core/*.c)
FW_SIM := $(FW)/sim/sim_plant.c
FW_POSIX := $(FW)/posix/target_main.c $(FW)/posix/target_options.c $(FW)/posix/stats_file.c $(FW)/posix/posix_rt.c
FW_HEADERS := $(wildcard $(FW)/*/*.h)
FW_ALL := $(FW_CORE) $(FW_SIM) $(FW_POSIX) $(FW)/posix/bare_loop.c $(FW)/test/parc_harness.c

firmware: $(FW_BUILD)/parc-target $(FW_BUILD)/bare-loop $(FW_BUILD)/libparc.so

$(FW_BUILD)/parc-target: $(FW_CORE) $(FW_SIM) $(FW_POSIX) $(FW_HEADERS)
	@mkdir -p $(@D)
	$(FW_CC) $(FW_CFLAGS) -o $@ $(FW_CORE) $(FW_SIM) $(FW_POSIX) -lm

$(FW_BUILD)/bare-loop: $(FW)/posix/bare_loop.c $(FW)/posix/posix_rt.c $(FW_HEADERS)
	@mkdir -p $(@D)
	$(FW_CC) $(FW_CFLAGS) -o $@ $(FW)/posix/bare_loop.c $(FW)/posix/posix_rt.c -lm

$(FW_BUILD)/libparc.so: $(FW_CORE) $(FW_SIM) $(FW)/test/parc_harness.c $(FW_HEADERS)
	@mkdir -p $(@D)
	$(FW_CC) $(FW_CFLAGS) -fPIC -shared -o $@ $(FW_CORE) $(FW_SIM) $(FW)/test/parc_harness.c -lm

# gcc's static analyser over every C file, warnings as errors; and the core's objects call nothing
# outside themselves but memcpy, memset and memmove (no heap, no OS, no libm)
firmware-analyze:
	@mkdir -p $(FW_BUILD)/analyze
	@for f in $(FW_ALL); do \
	    echo "gcc -fanalyzer $$f"; \
	    gcc $(FW_CFLAGS) -fanalyzer -c $$f -o $(FW_BUILD)/analyze/$$(basename $$f .c).o || exit 1; \
	done
	@objects="$(patsubst $(FW)/core/%.c,$(FW_BUILD)/analyze/%.o,$(FW_CORE))"; \
	outside=$$(comm -23 <(nm -u $$objects | awk 'NF == 2 {print $$2}' | sort -u) \
	                    <(nm --defined-only $$objects | awk 'NF == 3 {print $$3}' | sort -u) \
	          | grep -v -x -e memcpy -e memset -e memmove); \
	if [ -n "$$outside" ]; then echo "firmware/core calls outside itself: $$outside"; exit 1; fi
	@echo "firmware-analyze: clean; the core calls only memcpy, memset, memmove"

# the aims of firmware/README.md: the C target's tick lateness beside a bare loop, and missed periods
# beside the Python target's, each over a 60 s composed real-time session (about 4 min; needs root)
firmware-aims: setup firmware
	$(RUN) python bench/firmware_aims.py

bench: setup
	$(RUN) python bench/bench.py

loop-budget: setup
	$(RUN) python bench/loop_budget.py

robustness: setup
	$(RUN) python bench/robustness.py

motion-plants: setup
	$(RUN) python bench/motion_plants.py

kalman-input: setup
	$(RUN) python bench/kalman_input.py

tuning-procedure: setup
	$(RUN) python bench/tuning_procedure.py

spool-play: setup
	$(RUN) python bench/spool_play.py --plot docs/figures/spool_play.png

noise-floor: setup
	$(RUN) python bench/noise_floor.py --plot docs/figures/noise_floor.png

peaks: setup
	$(RUN) python bench/peaks.py --plot docs/figures/peaks.png

seed-spread: setup
	$(RUN) python bench/seed_spread.py --plot docs/figures/seed_spread.png

play-decision: setup
	$(RUN) python bench/play_decision.py

aim-bounds: setup
	$(RUN) python bench/aim_bounds.py

footprint: setup
	$(RUN) python bench/footprint.py

soak: setup
	$(RUN) python bench/soak.py

clean:
	rm -rf build install log
