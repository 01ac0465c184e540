# The rig's two commands are `make run` and `make test`; both set up what is
# missing first. See README.md.
SHELL := /bin/bash
ROOT := $(abspath .)
VENV := $(ROOT)/.venv
PY := $(VENV)/bin/python
BUILD := $(ROOT)/build
ISOLATE := $(ROOT)/tools/isolate
PYTHON ?= python3
RIG ?= powercube7
JOBS ?= $(shell nproc)

.PHONY: setup build test test-python test-cpp run run-distributed up spy lcm-spy bench reproduce faults clean help

help:
	@echo "make run     set up, build, start the rig and run the default scenario"
	@echo "make test    set up, build and run every test inside a private network namespace"
	@echo "make setup   install missing system packages and the Python venv (idempotent)"
	@echo "make build   CMake build of all C++ and of the message types (C++, Python, Java)"
	@echo "make up      start the rig and keep it running until Ctrl-C (RIG=powercube7|vertical2)"
	@echo "make spy     terminal monitor of the running rig; make lcm-spy: LCM's own spy (needs a display)"
	@echo "make bench   every benchmark, repeated; rewrites bench/RESULTS.md (REPEATS=3)"
	@echo "make reproduce  both papers' experiments; writes reproduction/REPORT.md"
	@echo "make faults  the fault-injection suite (tests/faults); writes docs/FAULTS.md (ARGS=\"-k can\")"

setup: $(VENV)/.setup-done
	@tools/setup-system

# The venv is rebuilt only when the pinned requirements or the package layout change.
$(VENV)/.setup-done: requirements.txt pyproject.toml
	@tools/setup-system
	@[ -x $(PY) ] || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q --disable-pip-version-check -r requirements.txt
	$(PY) -m pip install -q --disable-pip-version-check --no-deps --no-build-isolation -e .
	@echo "$(BUILD)/lcmtypes/python" > $$($(PY) -c 'import sysconfig; print(sysconfig.get_paths()["purelib"])')/rig_lcmtypes.pth
	@touch $@

build: setup
	@[ -f $(BUILD)/CMakeCache.txt ] || cmake -S . -B $(BUILD) -DCMAKE_BUILD_TYPE=Release \
	    -Dlcm_DIR=$$($(PY) -c 'import sysconfig, os; print(os.path.join(sysconfig.get_paths()["purelib"], "lib", "lcm", "cmake"))') > /dev/null
	cmake --build $(BUILD) -j $(JOBS)

test: build
	$(ISOLATE) $(MAKE) --no-print-directory test-cpp test-python

test-cpp:
	cd $(BUILD) && ctest --output-on-failure -j $(JOBS)

test-python:
	$(PY) -m pytest -q

LAW_powercube7 := ksom
LAW_vertical2 := pd-rbf
LAW ?= $(LAW_$(RIG))

run: build
	$(ISOLATE) $(VENV)/bin/rig run --rig $(RIG) --law $(LAW) $(ARGS)

run-distributed: build
	$(ISOLATE) $(VENV)/bin/rig run-distributed --rig $(RIG) --law $(LAW) $(or $(ARGS),--task positioning)

up: build
	$(ISOLATE) $(VENV)/bin/rig up --rig $(RIG) --law $(LAW) $(ARGS)

spy:
	tools/attach $(VENV)/bin/rig spy

lcm-spy:
	tools/attach env CLASSPATH=$(BUILD)/rig_lcmtypes.jar $(VENV)/bin/lcm-spy \
	    --lcm-url="$$($(PY) -c 'from rigcommon.config import lcm_url; print(lcm_url())')"

REPEATS ?= 3

bench: build
	$(ISOLATE) $(PY) bench/run_all.py --repeats $(REPEATS) $(ARGS)

reproduce: build
	$(ISOLATE) $(VENV)/bin/rig reproduce $(ARGS)

faults: build
	$(ISOLATE) $(VENV)/bin/rig faults $(ARGS)

clean:
	rm -rf $(BUILD)
