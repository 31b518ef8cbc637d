#!/usr/bin/env python3
"""Write the fuzzer's seed corpus (tests/fuzz/corpus/) from docs/protocol-vectors.json.

    python3 tests/fuzz/make_corpus.py [out_dir]

Each seed is one input of tests/fuzz/fuzz_firmware.h: a clock-step/mode byte, then line bytes or
length-prefixed messages. The
seeds are the host vectors alone (at three clock steps), every pair of host vectors, and the
sequences a host really sends (Hello, Configure, Plan, StateSequence APPEND, GetStatus, Stop):
framed here from the vectors' message bytes with their seq rewritten, so the fuzzer starts from
commands the firmware accepts and from running plans. Standard library only.
"""
import itertools
import json
import os
import sys

TOP = os.path.abspath(os.path.join(os.path.dirname(__file__), "..", ".."))


def crc16(data):
    crc = 0xFFFF
    for b in data:
        crc ^= b << 8
        for _ in range(8):
            crc = ((crc << 1) ^ 0x1021) & 0xFFFF if crc & 0x8000 else (crc << 1) & 0xFFFF
    return crc


def cobs(data):
    out, block = bytearray(), bytearray()
    for b in data:
        if b == 0:
            out += bytes([len(block) + 1]) + block
            block = bytearray()
        else:
            block.append(b)
            if len(block) == 254:
                out += b"\xff" + block
                block = bytearray()
    return bytes(out + bytes([len(block) + 1]) + block)


def frame(msg):
    crc = crc16(msg)
    return cobs(msg + bytes([crc & 0xFF, crc >> 8])) + b"\x00"


def varint(v):
    out = bytearray()
    while v >= 0x80:
        out.append((v & 0x7F) | 0x80)
        v >>= 7
    return bytes(out + bytes([v]))


def field(num, wire, payload):
    key = varint((num << 3) | wire)
    return key + (varint(payload) if wire == 0 else varint(len(payload)) + payload)


def envelope(seq, body_field, body):
    return field(1, 0, seq) + field(body_field, 2, body)


def main():
    out_dir = sys.argv[1] if len(sys.argv) > 1 else os.path.join(TOP, "tests", "fuzz", "corpus")
    with open(os.path.join(TOP, "docs", "protocol-vectors.json")) as f:
        vectors = json.load(f)["vectors"]
    frames = {v["name"]: bytes.fromhex(v["frame_hex"]) for v in vectors}
    host = [v["name"] for v in vectors if v["from"] == "host"]
    seeds = {}
    for name in frames:
        for step in (0, 28, 127):  # 0 ms, 448 ms, 2032 ms per frame (raw line mode)
            seeds["vec_%s_step%d" % (name, step)] = bytes([step]) + frames[name]
    for a, b in itertools.permutations(host, 2):
        seeds["pair_%s_%s" % (a, b)] = bytes([28]) + frames[a] + frames[b]

    plan_body = bytes.fromhex(next(v["message_hex"] for v in vectors if v["name"] == "plan_2step"))
    states_body = bytes.fromhex(next(v["message_hex"] for v in vectors if v["name"] == "states_append"))
    # The Plan and StateSequence bodies of the vectors, re-sent under new seqs and modes.
    plan = plan_body[2:][2:]            # strip "08 02" (seq) then "5a 11" (field 11, len 17)
    states = states_body[2:][2:]        # strip "08 03" then "62 09"
    session = [
        envelope(1, 10, b""),                                      # Hello
        envelope(2, 15, field(1, 0, 1500)),                        # Configure watchdog 1.5 s
        envelope(3, 11, plan),                                     # Plan 7: T1 x3, R x1
        envelope(4, 16, b""),                                      # GetStatus
        envelope(5, 11, field(1, 0, 7) + field(2, 0, 3) + plan[2:]),  # APPEND to plan 7
        envelope(6, 11, field(1, 0, 9) + field(2, 0, 1) + plan[2:]),  # plan 9 after the cycle
        envelope(7, 12, field(1, 0, 8) + states[4:]),               # states 0,15,9 replace now
        envelope(8, 12, states),                                   # APPEND states to plan 8
        envelope(9, 14, b""),                                      # Ping
        envelope(9, 14, b""),                                      # the same seq again: resend
        envelope(10, 13, b""),                                     # Stop
    ]
    seeds["session_all"] = bytes([28]) + b"".join(frame(m) for m in session)
    seeds["session_fast"] = bytes([1]) + b"".join(frame(m) for m in session)
    seeds["session_watchdog"] = bytes([127]) + b"".join(frame(m) for m in session[:3])
    # The same sessions in message mode (bit 7 of byte 0): [length][message], framed by the harness.
    lp = lambda msgs: b"".join(bytes([len(m)]) + m for m in msgs)
    seeds["msgs_session_all"] = bytes([0x80 | 28]) + lp(session)
    seeds["msgs_session_fast"] = bytes([0x80 | 1]) + lp(session)
    seeds["msgs_session_watchdog"] = bytes([0x80 | 127]) + lp(session[:3])
    for v in vectors:
        seeds["msgs_vec_" + v["name"]] = bytes([0x80 | 28]) + lp([bytes.fromhex(v["message_hex"])])
    # Frames at the receive buffer's edges (1024 bytes on the native build): one byte under,
    # exactly full, one over, far over; then a valid Hello, which must still be answered.
    hello = frames["hello"]
    for n in (1023, 1024, 1025, 1500):
        seeds["rxbuf_%d" % n] = bytes([1]) + bytes((i % 255) + 1 for i in range(n)) + b"\x00" + hello
    os.makedirs(out_dir, exist_ok=True)
    for name, data in sorted(seeds.items()):
        with open(os.path.join(out_dir, name), "wb") as f:
            f.write(data)
    print("%d seeds in %s" % (len(seeds), out_dir))


if __name__ == "__main__":
    main()
