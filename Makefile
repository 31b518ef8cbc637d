# The project's two entry points (see README.md):
#   make run    set up, build, and run the main job: the closed loop in simulation, default world
#   make test   set up, build every firmware environment, run every test
# Both set up everything on a fresh Debian 12 machine first (scripts/setup.sh, idempotent).

SHELL       := /bin/bash
.SHELLFLAGS := -o pipefail -c   # a failing build piped into grep still fails

PIO    := scripts/pio
PY     := .venv/bin/python
PYTEST := .venv/bin/pytest
WORLD  ?= worlds/world1.yaml
OUT    ?= out/run

.PHONY: setup firmware firmware-avr firmware-test host-test test test-avr test-realtime run clean

setup:
	@scripts/setup.sh

# The native firmware program: the host tests and the simulator talk to it over a pty.
firmware: setup
	@$(PIO) run -s -e native

# The images `pio run -e uno -t upload` flashes, with their flash and RAM use.
firmware-avr: setup
	@$(PIO) run -e uno -e nano -e mega | grep -E "^(Processing|RAM|Flash)|SUCCESS|FAILED|rror"
	@scripts/firmware_size.sh uno nano mega
	@$(MAKE) -s -C tools/avr-emulator   # the simavr runner for the uno image (docs/avr-emulation.md)

firmware-test: setup
	@$(PIO) test -e native
	@$(PIO) test -e native_sanitize

# Tests marked realtime (paced by the wall clock, so machine load bends their figures) run in
# test-realtime; the summary line of host-test counts them as deselected. The files run on every
# core (pytest-xdist), each file whole on one worker: its module fixtures and caches (a twin, a
# local Ray, the synthesized gaits) are made once, and its tests run in their written order.
host-test: firmware
	@$(PYTEST) -q -m "not realtime" -n auto --dist loadfile tests/host

test: firmware-test firmware-avr host-test

# The host-link tests on the emulated uno, paced to real time (about 3 min; not part of `make test`).
test-avr: firmware-avr
	@TERRESORO_TARGET=avr $(PYTEST) -q -rs tests/host/test_link_firmware.py tests/host/test_link_cli.py tests/host/test_link_protocol.py

# The tests paced by the wall clock (the emulated uno at real time in the closed loop, the link
# keeper against watchdogs of a few tens of ms of wall time).
test-realtime: firmware firmware-avr
	@$(PYTEST) -q -rs -m realtime tests/host

run: firmware
	@.venv/bin/terresoro plan-and-send --world $(WORLD) --sim --out $(OUT) --force

clean:
	rm -rf .pio out
