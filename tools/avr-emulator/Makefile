# The simavr runner for the flashed firmware image (see avr_emulator.c, docs/avr-emulation.md).
#   make -C tools/avr-emulator            builds build/avr-emulator/avr-emulator (repo root)
# Needs Debian's libsimavr-dev (static libsimavr.a) and libelf (runtime .so.1 is enough).
REPO   := $(abspath $(dir $(lastword $(MAKEFILE_LIST)))/../..)
OUTDIR := $(REPO)/build/avr-emulator
CC     ?= cc
CFLAGS ?= -O2 -g -Wall -Wextra -Wno-unused-parameter
LIBS   := -l:libsimavr.a -l:libelf.so.1 -lutil

$(OUTDIR)/avr-emulator: avr_emulator.c $(REPO)/firmware/hal/native/pty_port.h Makefile
	@mkdir -p $(OUTDIR)
	$(CC) $(CFLAGS) -I$(REPO)/firmware/hal/native -o $@ avr_emulator.c $(LIBS)

.PHONY: clean
clean:
	rm -f $(OUTDIR)/avr-emulator
