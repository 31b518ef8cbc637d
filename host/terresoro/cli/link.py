"""Commands that talk to the firmware: `info`, `send`, `firmware-sim`."""
from __future__ import annotations

import argparse
import signal
import sys
import time

from terresoro import gaitlib
from terresoro.cli import CommandError, argtypes
from terresoro.link import (LinkError, NativeFirmware, RobotLink, load_plan_file, run_plan)
from terresoro.link.avr import AvrEmulator
from terresoro.link.errors import LibraryMismatch
from terresoro.link.planfile import PlanFileError


def add_commands(sub) -> None:
    p = sub.add_parser("info", help="show the firmware's version, gait library hash and gaits")
    _port_args(p)
    p.add_argument("--library", default=str(gaitlib.DEFAULT_LIBRARY),
                   help="host gait library file to compare with (default: %(default)s)")
    p.set_defaults(func=cmd_info)

    p = sub.add_parser("send", help="send a plan file to the robot and show its progress until done")
    _port_args(p)
    p.add_argument("--plan", required=True, help="plan file written by `terresoro plan --out`"
                   " (checked as a whole against the firmware's gaits and queue before anything is sent)")
    p.add_argument("--mode", default="now", choices=["now", "after_cycle", "after_step", "append"],
                   help="how the plan takes over from what runs (default: now)")
    p.set_defaults(func=cmd_send)

    p = sub.add_parser("firmware-sim", help="run the native firmware on a pty and print the port")
    p.add_argument("--binary", help="native firmware program (default: $TERRESORO_FIRMWARE or"
                                    " .pio/build/native/terresoro-firmware); with --avr the emulator"
                                    " (default: build/avr-emulator/avr-emulator)")
    p.add_argument("--speed", type=_speed, help="firmware ms per wall ms (default: the program's, 1);"
                                                 " with --avr also 'max' (as fast as it emulates)")
    p.add_argument("--trace", help="write the limb/state trace to this file")
    p.add_argument("--watchdog-ms", type=argtypes.seed, help="watchdog timeout, firmware ms (0 = off)")
    p.add_argument("--avr", action="store_true",
                   help="run the flashed uno image under simavr instead (docs/avr-emulation.md)")
    p.add_argument("--elf", help="with --avr: the AVR image (default: $TERRESORO_AVR_ELF or"
                                 " .pio/build/uno/firmware.elf)")
    p.set_defaults(func=cmd_firmware_sim)


def _speed(text: str):
    if text == "max":
        return text
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"--speed must be a number or 'max', got {text!r}") from None
    if not value > 0:
        raise argparse.ArgumentTypeError(f"--speed must be > 0, got {text!r}")
    return value


def _port_args(p) -> None:
    p.add_argument("--port", required=True, help="serial device or pyserial URL, e.g. /dev/ttyACM0")
    p.add_argument("--baud", type=argtypes.count, default=115200, help="baud rate")
    p.add_argument("--timeout", type=argtypes.positive, default=1.0, help="seconds to wait for each reply")


def _open(args, library=None) -> RobotLink:
    try:
        return RobotLink.open(args.port, library=library, timeout=args.timeout, baudrate=args.baud)
    except (LinkError, gaitlib.GaitLibraryError) as exc:
        raise CommandError(str(exc)) from None


def cmd_info(args) -> int:
    try:
        lib = gaitlib.load_library(args.library)
    except gaitlib.GaitLibraryError as exc:
        raise CommandError(str(exc)) from None
    with _open(args) as link:
        info = link.info
        match = "matches" if info.library_hash == lib.hash else "DIFFERS from"
        print(f"firmware      {info.firmware_version} on {info.board or '?'} ({args.port})")
        print(f"library hash  0x{info.library_hash:08x} ({match} {lib.path}: 0x{lib.hash:08x})")
        print(f"transition    {info.transition_ms} ms, clock x{info.clock_speed or 1}")
        print(f"capacity      {info.max_steps} steps, {info.max_states} states, frames <= {info.max_frame} bytes")
        print(f"watchdog      {info.watchdog_ms} ms" if info.watchdog_ms else "watchdog      off")
        print("gaits")
        for g in info.gaits:
            print(f"  {g.name:<8} {' '.join(f'{s:04b}' for s in g.states)}")
    return 0 if match == "matches" else 1


def cmd_send(args) -> int:
    from terresoro.interrupt import first_interrupt_only
    from terresoro.link.runner import check_plan
    try:
        plan = load_plan_file(args.plan)
    except PlanFileError as exc:
        raise CommandError(str(exc)) from None
    # From here on a first Ctrl-C (or SIGTERM) raises KeyboardInterrupt and later ones are
    # ignored, so the Stop below always goes out.
    with first_interrupt_only(), _open(args) as link:
        if plan.library_hash != link.info.library_hash:
            raise CommandError(str(LibraryMismatch(f"plan file {plan.path} (gait library"
                                                   f" {plan.library_name!r})", plan.library_hash,
                                                   link.info.library_hash)))
        try:
            check_plan(link.info, plan.steps)      # the whole plan, before the first byte
        except LinkError as exc:
            raise CommandError(f"{plan.path}: {exc}") from None
        n = len(plan.steps)
        print(f"sending {plan.path}: {n} steps, {plan.total_cycles} cycles, about"
              f" {link.plan_wall_time(plan.steps):.1f} s", flush=True)

        def progress(run, ev):
            if ev.kind == "CYCLE_DONE" and ev.step_index < n:
                gait, cycles = plan.steps[ev.step_index]
                print(f"  step {ev.step_index + 1}/{n} {gait}: cycle {ev.cycle_index + 1}/{cycles}"
                      f"  (t={ev.time_ms} ms)", flush=True)
            elif ev.kind == "STEP_DONE" and ev.step_index < n:
                print(f"  step {ev.step_index + 1}/{n} {plan.steps[ev.step_index][0]} done", flush=True)

        try:
            run = run_plan(link, plan.steps, mode=args.mode, on_event=progress)
        except KeyboardInterrupt:
            _stop(link)
            print("terresoro send: interrupted: robot stopped, limbs released", file=sys.stderr)
            return 130
        except LinkError as exc:
            stopped = _stop(link)
            raise CommandError(f"{exc}; {stopped}") from None
        if not run.done:
            print(f"plan {run.plan_id} stopped early: {run.end.reason}", file=sys.stderr)
            return 1
        print(f"plan {run.plan_id} done at t={run.end.time_ms} ms")
    return 0


def _stop(link) -> str:
    """Send Stop (whatever state the plan is in); what happened, for the message."""
    try:
        link.stop()
        return "robot stopped, limbs released"
    except LinkError as exc:
        return f"the Stop could not be sent ({exc}): check the robot"


def cmd_firmware_sim(args) -> int:
    if args.trace:
        from terresoro.outfile import check_output, refuse_inputs
        refuse_inputs({"--trace": args.trace}, {"--elf": args.elf, "--binary": args.binary})
        check_output(args.trace, "--trace")
    try:
        if args.avr:
            fw = AvrEmulator(args.elf, speed=args.speed, trace=args.trace, watchdog_ms=args.watchdog_ms,
                             emulator=args.binary)
        elif args.speed == "max" or args.elf:
            raise CommandError("--speed max and --elf need --avr (the native program takes a number)")
        else:
            fw = NativeFirmware(args.binary, speed=args.speed, trace=args.trace, watchdog_ms=args.watchdog_ms)
        port = fw.start()
    except LinkError as exc:
        raise CommandError(str(exc)) from None
    # SIGTERM ends the simulator as Ctrl-C does, so the firmware process never outlives us.
    signal.signal(signal.SIGTERM, _interrupt)
    print(port, flush=True)
    what = "AVR emulator (uno image)" if args.avr else "native firmware"
    print(f"firmware-sim: {what} pid {fw.pid} serves {port}; e.g. `terresoro info --port {port}`."
          f" Ctrl-C stops it.", file=sys.stderr, flush=True)
    try:
        while fw.alive():
            time.sleep(0.5)
    except KeyboardInterrupt:
        pass
    finally:
        code = fw.stop()
    if code not in (0, None, -signal.SIGTERM):
        raise CommandError(f"{what} exited with code {code}: {fw.stderr_tail.strip()}")
    return 0


def _interrupt(signum, frame):
    raise KeyboardInterrupt
