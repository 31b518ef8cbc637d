"""`terresoro gaits ...` end to end on the measured data and on the primitives model (offline)."""
import json
import math
from pathlib import Path

import pytest

from terresoro.cli import main
from terresoro.gaitlib import load_library
from terresoro.primitives import read_primitives

REPO = Path(__file__).resolve().parents[2]
NS = str(REPO / "data" / "primitives" / "terresoro-ns.csv")


def test_offline_pipeline_tour_learn_synthesize_characterize_export(tmp_path, capsys):
    prim = tmp_path / "tour.csv"
    assert main(["gaits", "euler", "--seed", "7", "--trials", "5", "--model", NS, "--out-primitives",
                 str(prim), "--out", str(tmp_path / "circuits.json"), "--no-progress"]) == 0
    table = read_primitives(prim)
    assert len(table) == 1200 and table.trials == [1, 2, 3, 4, 5]
    assert "MODEL" in table.comments[0]
    circuits = json.loads((tmp_path / "circuits.json").read_text())["trials"]
    assert [len(c["states"]) for c in circuits] == [241] * 5

    assert main(["gaits", "learn", str(prim), "--out", str(tmp_path / "model.json")]) == 0
    assert "learned 240 edges" in capsys.readouterr().out

    lib_path = tmp_path / "gaits.json"
    assert main(["gaits", "synthesize", "--primitives", NS, "--out", str(lib_path), "--compare",
                 "--cost", "cycle"]) == 0
    out = capsys.readouterr().out
    assert "exact SE(2)" in out and "lazy cuts" in out and "| T1..T4 total |" in out
    lib = load_library(lib_path)
    assert lib.names() == ["R", "T1", "T2", "T3", "T4"]

    char_path = tmp_path / "char.json"
    assert main(["gaits", "characterize", "--library", str(lib_path), "--cycles", "30", "--model", NS,
                 "--out", str(char_path), "--no-progress"]) == 0
    char = load_library(char_path)
    assert char.hash == lib.hash and all(g.covariance is not None for g in char.gaits)

    out_dir = tmp_path / "fw"
    assert main(["gaits", "export", "--library", str(char_path), "--out-dir", str(out_dir)]) == 0
    header = (out_dir / "gait_table.h").read_text() + (out_dir / "gait_table.c").read_text()
    assert f"{lib.hash:08x}".lower() in header.lower()


@pytest.mark.parametrize("argv, message", [
    (["gaits", "synthesize", "--primitives", NS, "--out", "{tmp}/x.json", "--eps-theta", "0",
      "--max-length", "2", "--cost", "cycle"], "infeasible"),
    (["gaits", "synthesize", "--primitives", NS, "--out", "{tmp}/x.json", "--max-drift", "0",
      "--max-length", "2"], "infeasible"),
    (["gaits", "synthesize", "--primitives", NS, "--out", "{tmp}/x.json", "--reference", "{tmp}/none.json"],
     "gait library file not found"),
    (["gaits", "synthesize", "--primitives", "{tmp}/none.csv", "--out", "{tmp}/x.json"], "primitives file not found"),
    (["gaits", "characterize", "--library", "{tmp}/none.json", "--out", "{tmp}/y.json", "--model", NS],
     "gait library file not found"),
    (["gaits", "characterize", "--library", str(REPO / "gaits" / "reference.json"), "--out", "{tmp}/y.json"],
     "needs a runner"),
    (["gaits", "euler", "--trials", "0"], "--trials"),
])
def test_user_errors_are_one_clear_line(tmp_path, capsys, argv, message):
    argv = [a.replace("{tmp}", str(tmp_path)) for a in argv]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert message in err and err.startswith("terresoro gaits ")
    assert not (tmp_path / "x.json").exists()


def test_characterize_records_the_pose_at_each_state(tmp_path, capsys):
    from mcap_read import read_mcap
    from terresoro.gaitlib import load_library
    lib = load_library(REPO / "gaits" / "reference.json")
    rec = tmp_path / "char.mcap"
    assert main(["gaits", "characterize", "--library", str(REPO / "gaits" / "reference.json"), "--cycles", "3",
                 "--model", NS, "--out", str(tmp_path / "c.json"), "--no-progress", "--mcap", str(rec)]) == 0
    assert f"wrote {rec}" in capsys.readouterr().out
    msgs = read_mcap(rec)
    # one sequence per gait: its states 3 times and the first again
    n = sum(len(g.states) * 3 + 1 for g in lib.gaits)
    assert len(msgs["/log/state"]) == len(msgs["/robot/pose_state"]) == n
    seq = [m.decoded for m in msgs["/log/state"]]
    assert [s["sequence"] for s in seq] == [k + 1 for k, g in enumerate(lib.gaits) for _ in range(len(g.states) * 3 + 1)]
    first = lib.gaits[0]
    assert [s["state"] for s in seq[:len(first.states) * 3 + 1]] == list(first.states) * 3 + [first.states[0]]
    t = [m.log_time for m in msgs["/log/state"]]
    assert t == sorted(t) and len(set(t)) == len(t)
    for s, m in zip(seq[::7], msgs["/robot/pose_state"][::7]):
        q = m.decoded.pose.orientation
        assert math.degrees(2 * math.atan2(q.z, q.w)) == pytest.approx((s["pose"][2] + 180) % 360 - 180, abs=1e-6)
