"""The output-safety helpers on their own: atomic writes, outputs onto inputs, run folders,
the shared argparse types and the Ctrl-C guard (the CLI cases are test_cli_robustness.py)."""
from __future__ import annotations

import argparse
import math
import os
import signal

import pytest

from terresoro.cli import argtypes
from terresoro.interrupt import first_interrupt_only
from terresoro.loop import session
from terresoro.outfile import OutputError, atomic_path, atomic_write, check_output, refuse_inputs


def test_an_interrupted_write_leaves_the_old_file_and_no_temporary(tmp_path):
    target = tmp_path / "plan.json"
    target.write_text("old\n")
    with pytest.raises(RuntimeError):
        with atomic_path(target) as tmp:
            tmp.write_text("half a new fi")
            raise RuntimeError("interrupted mid-write")
    assert target.read_text() == "old\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["plan.json"]
    atomic_write(target, "new\n")
    assert target.read_text() == "new\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["plan.json"]


def test_atomic_write_keeps_the_file_mode(tmp_path):
    target = tmp_path / "x.csv"
    target.write_text("a\n")
    os.chmod(target, 0o640)
    atomic_write(target, "b\n")
    assert (target.stat().st_mode & 0o777) == 0o640


def test_an_output_reached_through_a_link_or_dots_is_still_the_input(tmp_path):
    world = tmp_path / "world.yaml"
    world.write_text("x")
    (tmp_path / "sub").mkdir()
    os.symlink(world, tmp_path / "link.yaml")
    for out in (tmp_path / "link.yaml", tmp_path / "sub" / ".." / "world.yaml"):
        with pytest.raises(OutputError, match=r"is an input of this command \(--world"):
            refuse_inputs({"--out": out}, {"--world": world})
    refuse_inputs({"--out": tmp_path / "plan.json"}, {"--world": world, "--gaits": None})


def test_check_output_names_the_option(tmp_path):
    with pytest.raises(OutputError, match=r"--out .*: folder .* does not exist"):
        check_output(tmp_path / "no" / "x.json", "--out")
    with pytest.raises(OutputError, match="is a folder"):
        check_output(tmp_path, "--plot")
    assert check_output(tmp_path / "x.json", "--out") == tmp_path / "x.json"


def test_a_run_folder_is_refused_unless_force_which_clears_the_earlier_run(tmp_path):
    out = tmp_path / "run"
    out.mkdir()
    for name in ("summary.json", "log.jsonl", "report.png"):
        (out / name).write_text("earlier run")
    (out / "notes.txt").write_text("the user's own file")
    with pytest.raises(session.SessionError, match="already holds a run"):
        session.prepare_out(out)
    session.prepare_out(out, force=True)
    assert sorted(p.name for p in out.iterdir()) == ["notes.txt"]
    with pytest.raises(session.SessionError, match="is a file"):
        session.prepare_out(out / "notes.txt")


def test_default_run_folders_never_collide(tmp_path):
    first = session.default_out(tmp_path)
    first.mkdir()
    second = session.default_out(tmp_path)
    assert second != first and second.parent == tmp_path and second.name.startswith(first.name)


@pytest.mark.parametrize("parse, text, ok", [
    (argtypes.seed, "0", 0), (argtypes.seed, "-1", None), (argtypes.seed, "1.5", None),
    (argtypes.positive, "0", None), (argtypes.positive, "1e-3", 1e-3), (argtypes.positive, "inf", None),
    (argtypes.non_negative, "0", 0.0), (argtypes.finite, "nan", None),
    (argtypes.float_range(0, allow_inf=True), "inf", math.inf),
    (argtypes.float_range(0, 4, lo_open=True), "4", 4.0), (argtypes.float_range(0, 4, lo_open=True), "4.01", None),
    (argtypes.float_range(0, 0.5, lo_open=True, hi_open=True), "0.5", None),
    (argtypes.float_range(0, 0.5, lo_open=True, hi_open=True), "0.499", 0.499),
    (argtypes.xy, "-5,62", (-5.0, 62.0)), (argtypes.xy, "1,2,3", None), (argtypes.xy, "1,inf", None),
    (argtypes.pose, "20,62,45", (20.0, 62.0, 45.0)), (argtypes.int_range(0, 15), "16", None),
])
def test_argument_types(parse, text, ok):
    if ok is None:
        with pytest.raises(argparse.ArgumentTypeError):
            parse(text)
    else:
        assert parse(text) == ok


@pytest.fixture
def ctrl_c_handled_as_in_a_terminal():
    # A process started in the background by a shell without job control begins with SIGINT
    # ignored (CI's may); the test needs the handlers a terminal gives, which are neither the
    # block's own nor SIG_IGN, so that "restored" can fail.
    before = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
    signal.signal(signal.SIGINT, signal.default_int_handler)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    yield
    for s, h in before.items():
        signal.signal(s, h)


def test_after_the_first_interrupt_the_clean_up_runs_to_its_end(ctrl_c_handled_as_in_a_terminal):
    done = []
    with pytest.raises(KeyboardInterrupt):
        with first_interrupt_only():
            try:
                os.kill(os.getpid(), signal.SIGINT)
                for _ in range(1000):          # the handler runs between bytecodes
                    pass
                pytest.fail("no KeyboardInterrupt")
            except KeyboardInterrupt:
                os.kill(os.getpid(), signal.SIGINT)     # a second Ctrl-C during the clean-up
                os.kill(os.getpid(), signal.SIGTERM)
                for _ in range(1000):
                    pass
                done.append("stop sent")
                raise
    assert done == ["stop sent"]
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler    # restored
    assert signal.getsignal(signal.SIGTERM) is signal.SIG_DFL
