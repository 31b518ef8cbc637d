"""terresoro.link.lockstep.LockstepClock: the host end of the lockstep control channel
(LOCKSTEP.md), against the other end of a real socketpair written by hand: what the host sends,
how it reads `AT T TX`, and that EOF and garbage give one clear LockstepError. The boards' own
ends are tested with the boards (tests/host/test_avr_lockstep.py)."""
from __future__ import annotations

import socket
import threading

import pytest

from terresoro.link.lockstep import LockstepClock, LockstepError


@pytest.fixture
def pair():
    host, board = socket.socketpair()
    yield LockstepClock(host, timeout=5.0), board
    host.close()
    board.close()


def answer(board, reply: bytes) -> bytes:
    """Read one request line from the host, send `reply`; the request."""
    got = b""
    while not got.endswith(b"\n"):
        got += board.recv(1)
    board.sendall(reply)
    return got


def test_advance_sends_the_line_and_returns_time_and_tx(pair):
    clock, board = pair
    board.sendall(b"AT 450 12\n")        # the reply may be ready before the request is read
    assert clock.advance(450) == (450, 12)
    assert board.recv(64) == b"ADVANCE 450\n"
    assert (clock.t_ms, clock.tx_bytes) == (450, 12)


def test_now_and_a_reply_split_over_two_reads(pair):
    clock, board = pair
    board.sendall(b"AT 7")
    board.sendall(b" 3\nAT 9 5\n")
    assert clock.now() == (7, 3)
    assert clock.now() == (9, 5)         # the second line was buffered
    assert board.recv(64) == b"NOW\nNOW\n"


def test_an_advance_below_now_gets_the_boards_time(pair):
    clock, board = pair
    board.sendall(b"AT 900 0\nAT 900 0\n")
    assert clock.advance(900) == (900, 0)
    assert clock.advance(100) == (900, 0)


@pytest.mark.parametrize("reply, match", [
    (b"OK\n", r"answered b'OK' to 'ADVANCE 5'"),
    (b"AT 5\n", r"not 'AT <ms> <tx bytes> \[<next ms> \| -\]'"),
    (b"AT -5 0\n", r"not 'AT <ms> <tx bytes>"),
    (b"AT 5 0 soon\n", r"not 'AT <ms> <tx bytes>"),
    (b"AT 5 0 9 9\n", r"not 'AT <ms> <tx bytes>"),
    (b"AT 4 0\n", r"time 4 < 5"),
    (b"x" * 300, r"no line end"),
])
def test_garbage_is_one_clear_error(pair, reply, match):
    clock, board = pair
    board.sendall(reply)
    with pytest.raises(LockstepError, match=match):
        clock.advance(5)


def test_the_next_deadline_is_read_when_the_board_tells_it(pair):
    clock, board = pair
    board.sendall(b"AT 450 12 900\nAT 900 20 -\nAT 950 20\n")
    assert clock.advance(450) == (450, 12) and clock.next_ms == 900
    assert clock.advance(900) == (900, 20) and clock.next_ms == float("inf")   # nothing scheduled
    assert clock.advance(950) == (950, 20) and clock.next_ms is None           # not told
    board.sendall(b"AT 950 20 1400\n")
    clock.now()
    clock.written_to()                   # the host wrote to the board: it may have changed plans
    assert clock.next_ms is None


def test_a_clock_going_back_is_refused(pair):
    clock, board = pair
    board.sendall(b"AT 10 8\nAT 10 7\n")
    clock.now()
    with pytest.raises(LockstepError, match="went back"):
        clock.now()


def test_eof_while_waiting_names_the_request(pair):
    clock, board = pair

    def die_half_way():
        answer(board, b"AT 1")
        board.close()

    peer = threading.Thread(target=die_half_way)
    peer.start()
    with pytest.raises(LockstepError, match=r"channel closed \(after 'NOW'\); partial b'AT 1'"):
        clock.now()
    peer.join()


def test_a_board_already_gone_is_one_clear_error(pair):
    clock, board = pair
    board.close()
    with pytest.raises(LockstepError, match=r"lockstep clock(: \[Errno 32\] Broken pipe| channel closed)"):
        clock.advance(1)


def test_close_gives_the_board_eof(pair):
    clock, board = pair
    clock.close()
    assert board.recv(16) == b""


def test_numpy_style_integers_are_times(pair):
    clock, board = pair
    board.sendall(b"AT 3 0\n")

    class Ms:   # anything with __index__, as numpy's integers
        def __index__(self):
            return 3

    assert clock.advance(Ms()) == (3, 0)
    assert board.recv(64) == b"ADVANCE 3\n"


@pytest.mark.parametrize("bad", [-1, 1.5, "10", True])
def test_a_bad_time_is_refused_before_sending(pair, bad):
    clock, board = pair
    with pytest.raises(ValueError, match="integer number of ms"):
        clock.advance(bad)
    board.setblocking(False)
    with pytest.raises(BlockingIOError):
        board.recv(16)
