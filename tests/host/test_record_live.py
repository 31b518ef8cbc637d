"""`plan-and-send --live`: a Foxglove WebSocket client connected during a simulated run.

The client is the `websockets` package speaking the Foxglove WebSocket protocol by hand
(subprotocol foxglove.sdk.v1, which foxglove-sdk's server asks for; foxglove.websocket.v1 was
its earlier name, with the same frames): serverInfo and advertise come as JSON text,
the client subscribes to every advertised channel, messages come as binary frames (opcode 1,
uint32 subscription id, uint64 log time in ns, payload).
"""
import json
import re
import struct
import subprocess
import sys
import threading
import time
from pathlib import Path

from websockets.exceptions import ConnectionClosed
from websockets.sync.client import connect

from terresoro.loop.session import REPO

CLI = [str(Path(sys.executable).with_name("terresoro"))]   # the installed console script
SUBPROTOCOLS = ["foxglove.sdk.v1", "foxglove.websocket.v1"]
# Channels a short run has from its first plan on (a late subscriber is sent the last message
# of each again, so the scene logged once at the start reaches it too).
EXPECTED = {"/camera/image", "/camera/markers", "/robot/pose", "/robot/pose_true", "/tf",
            "/world/scene", "/plan/scene", "/plan/poses", "/events", "/loop/state", "/log/plan"}


def _start_run(tmp_path):
    cmd = CLI + ["plan-and-send", "--sim", "--world", "worlds/world1.yaml",
           "--goal", "22", "78", "--camera-scale", "0.4", "--seed", "3", "--out", str(tmp_path / "run"),
           "--no-report", "--live", "--live-port", "0", "--live-hold-s", "3"]
    proc = subprocess.Popen(cmd, cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    found, lines = {}, []
    ready = threading.Event()

    def read_stderr():
        for line in proc.stderr:
            lines.append(line)
            m = re.search(r"live view: (ws://[\d.]+:(\d+))", line)
            if m and not ready.is_set():
                found["url"], found["port"] = m.group(1), int(m.group(2))
                ready.set()
        ready.set()
    threading.Thread(target=read_stderr, daemon=True).start()
    ready.wait(120)
    return proc, found, lines


def test_a_live_client_gets_every_advertised_channel(tmp_path):
    proc, found, lines = _start_run(tmp_path)
    try:
        assert "url" in found, "".join(lines)
        assert found["url"].startswith("ws://127.0.0.1:") and found["port"] > 0
        advertised, got, subs = {}, {}, {}
        with connect(found["url"], subprotocols=SUBPROTOCOLS, open_timeout=30,
                     max_size=None) as ws:
            assert ws.subprotocol in SUBPROTOCOLS
            deadline = time.monotonic() + 180
            while time.monotonic() < deadline:
                try:
                    msg = ws.recv(timeout=10)
                except TimeoutError:
                    if proc.poll() is not None:
                        break
                    continue
                except ConnectionClosed:
                    break            # the run ended and its server stopped
                if isinstance(msg, str):
                    doc = json.loads(msg)
                    m = (re.search(r"unknown channel(?: id)?:? (\d+)", doc.get("message", ""), re.I)
                         if doc.get("op") == "status" else None)
                    if m and int(m.group(1)) in advertised:
                        # foxglove-sdk 0.30 now and then refuses a subscription sent the instant
                        # a channel is advertised ("Unknown channel ID"): ask again.
                        time.sleep(0.2)
                        subs[len(subs) + 1] = int(m.group(1))
                        ws.send(json.dumps({"op": "subscribe", "subscriptions": [
                            {"id": len(subs), "channelId": int(m.group(1))}]}))
                    if doc.get("op") == "advertise":
                        new = []
                        for ch in doc["channels"]:
                            advertised[ch["id"]] = ch
                            subs[len(subs) + 1] = ch["id"]
                            new.append({"id": len(subs), "channelId": ch["id"]})
                        ws.send(json.dumps({"op": "subscribe", "subscriptions": new}))
                elif msg and msg[0] == 1:
                    sub_id, log_time = struct.unpack_from("<IQ", msg, 1)
                    topic = advertised[subs[sub_id]]["topic"]
                    got.setdefault(topic, (log_time, msg[13:]))
        assert proc.wait(60) == 0, "".join(lines)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    topics = {ch["topic"] for ch in advertised.values()}
    assert EXPECTED <= topics
    assert {ch["topic"]: ch["schemaName"] for ch in advertised.values()}["/robot/pose"] == "foxglove.PoseInFrame"
    assert set(got) == topics, f"no message on {sorted(topics - set(got))}"
    state = json.loads(got["/loop/state"][1])
    assert {"t_s", "x_cm", "y_cm", "theta_deg"} <= set(state)
    assert got["/loop/state"][0] == round(state["t_s"] * 1e9)


def test_a_live_port_in_use_is_one_line_and_leaves_no_file(tmp_path):
    import socket
    with socket.socket() as busy:
        busy.bind(("127.0.0.1", 0))
        busy.listen()
        port = busy.getsockname()[1]
        run = subprocess.run(CLI + ["plan-and-send", "--sim", "--world", "worlds/world1.yaml", "--quiet",
                                    "--out", str(tmp_path / "run"), "--live", "--live-port", str(port)],
                             cwd=REPO, capture_output=True, text=True, timeout=300)
    assert run.returncode == 2
    lines = run.stderr.strip().splitlines()
    assert len(lines) == 1 and f"--live-port {port}" in lines[0] and "Traceback" not in run.stderr
    assert not (tmp_path / "run" / "run.mcap").exists() and not (tmp_path / "run" / "log.jsonl").exists()


def test_a_late_subscriber_gets_the_last_message_of_each_channel():
    from terresoro.record import Sink
    sink = Sink(None, live_port=0)
    try:
        sink.log_json("/once", {"n": 1}, 5)
        sink.log_json("/once", {"n": 2}, 7)          # the last one is what a late viewer needs
        got = {}
        with connect(sink.live_url, subprotocols=SUBPROTOCOLS, open_timeout=30) as ws:
            deadline = time.monotonic() + 30
            advertised = {}
            while "/once" not in got and time.monotonic() < deadline:
                try:
                    msg = ws.recv(timeout=2)
                except TimeoutError:
                    continue
                if isinstance(msg, str):
                    doc = json.loads(msg)
                    if doc.get("op") == "advertise":
                        for ch in doc["channels"]:
                            advertised[ch["id"]] = ch["topic"]
                            ws.send(json.dumps({"op": "subscribe", "subscriptions": [
                                {"id": ch["id"], "channelId": ch["id"]}]}))
                elif msg[0] == 1:
                    sub_id, log_time = struct.unpack_from("<IQ", msg, 1)
                    got[advertised[sub_id]] = (log_time, json.loads(msg[13:]))
    finally:
        sink.close()
    assert got["/once"] == (7, {"n": 2})
