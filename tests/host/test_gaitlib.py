"""The gait library file: the reference library, its hash, and validation errors."""
import binascii
import copy
import json

import numpy as np
import pytest

from terresoro.gaitlib import GaitLibraryError, library_hash, load_library, parse_library


def test_reference_library_loads():
    lib = load_library()
    assert lib.name == "reference"
    assert lib.names() == ["R", "T1", "T2", "T3", "T4"]
    assert [g.kind for g in lib.gaits] == ["rotation"] + ["translation"] * 4
    r = lib["R"]
    assert r.states == (15, 6, 4, 10, 13) and r.period_s == pytest.approx(2.25)
    assert lib["T1"].motion[2] == pytest.approx(np.radians(2.37))


def test_hash_definition_matches_hand_computed_crc():
    # CRC-32 (IEEE) over: name, 0x00, n_states, states... for each gait in order
    lib = load_library()
    buf = b"".join(g.name.encode() + b"\x00" + bytes([len(g.states)]) + bytes(g.states)
                   for g in lib.gaits)
    assert lib.hash == binascii.crc32(buf) & 0xFFFFFFFF
    assert library_hash([("A", (1, 2))]) == binascii.crc32(b"A\x00\x02\x01\x02")


def test_hash_ignores_motions_but_not_order():
    doc = json.loads(load_library().path.read_text())
    other = copy.deepcopy(doc)
    other["gaits"][1]["motion_per_cycle"]["dx_cm"] = 9.0
    assert parse_library(other).hash == parse_library(doc).hash
    other["gaits"][1], other["gaits"][2] = other["gaits"][2], other["gaits"][1]
    assert parse_library(other).hash != parse_library(doc).hash


def test_round_trip(tmp_path):
    lib = load_library()
    lib.save(tmp_path / "copy.json")
    again = load_library(tmp_path / "copy.json")
    assert again.hash == lib.hash
    assert [g.motion for g in again.gaits] == [g.motion for g in lib.gaits]


def _doc():
    return json.loads(load_library().path.read_text())


def _with_transitions(d, i=0):
    """Gait i of ``d`` with a transition per state (Gait.transitions); returns that list."""
    g = d["gaits"][i]
    g["transitions"] = [{"to_state": s, "dx_cm": 0.1 * k, "dy_cm": -0.2, "dtheta_deg": 1.5,
                         "covariance": np.diag([0.01, 0.02, 0.5]).tolist()}
                        for k, s in enumerate(g["states"])]
    return g["transitions"]


def test_transitions_round_trip_in_the_cycles_order(tmp_path):
    doc = _doc()
    _with_transitions(doc, 2)
    (tmp_path / "t.json").write_text(json.dumps(doc))
    load_library(tmp_path / "t.json").save(tmp_path / "again.json")
    g = load_library(tmp_path / "again.json").gaits[2]
    assert [t.to_state for t in g.transitions] == list(g.states)
    assert g.transitions[1].motion == pytest.approx((0.1, -0.2, np.radians(1.5)))
    np.testing.assert_allclose(g.transitions[2].covariance, np.diag([0.01, 0.02, 0.5]))
    assert load_library().gaits[2].transitions == ()      # a library without them


@pytest.mark.parametrize("mutate, field", [
    (lambda d: d.pop("transition_ms"), "transition_ms"),
    (lambda d: d["gaits"][0].pop("kind"), "gaits[0].kind"),
    (lambda d: d["gaits"][1].update(kind="hop"), "gaits[1].kind"),
    (lambda d: d["gaits"][2].update(states=[1, 1, 2]), "gaits[2].states"),
    (lambda d: d["gaits"][2].update(states=[1, 16]), "gaits[2].states"),
    (lambda d: d["gaits"][3]["motion_per_cycle"].pop("dy_cm"), "gaits[3].motion_per_cycle.dy_cm"),
    (lambda d: d["gaits"][3]["motion_per_cycle"].update(dx_cm="fast"), "gaits[3].motion_per_cycle.dx_cm"),
    (lambda d: d["gaits"][4].update(covariance=[[1, 0], [0, 1]]), "gaits[4].covariance"),
    (lambda d: d["gaits"][4].update(name="T1"), "gaits[4].name"),
    (lambda d: d["gaits"][4].update(name="TOOLONGNAME"), "gaits[4].name"),
    # names the firmware's table generator refuses (a space; a NUL ends the name in the hash)
    (lambda d: d["gaits"][4].update(name="T 4"), "gaits[4].name"),
    (lambda d: d["gaits"][4].update(name="T\x004"), "gaits[4].name"),
    (lambda d: d["gaits"][0].update(transitions={"to_state": 2}), "gaits[0].transitions"),
    (lambda d: _with_transitions(d).pop(), "gaits[0].transitions"),
    (lambda d: _with_transitions(d)[1].update(to_state=3), "gaits[0].transitions[1].to_state"),
    (lambda d: _with_transitions(d)[0].update(dx_cm="far"), "gaits[0].transitions[0].dx_cm"),
    (lambda d: _with_transitions(d)[0].pop("dtheta_deg"), "gaits[0].transitions[0].dtheta_deg"),
    (lambda d: _with_transitions(d)[2].update(covariance=[[1, 2], [3, 4]]),
     "gaits[0].transitions[2].covariance"),
])
def test_bad_library_names_the_field(mutate, field):
    doc = _doc()
    mutate(doc)
    with pytest.raises(GaitLibraryError) as exc:
        parse_library(doc, "bad.json")
    assert "bad.json" in str(exc.value) and field in str(exc.value)


def test_missing_and_broken_files(tmp_path):
    with pytest.raises(GaitLibraryError, match="not found"):
        load_library(tmp_path / "nope.json")
    (tmp_path / "broken.json").write_text("{")
    with pytest.raises(GaitLibraryError, match="broken.json: not valid JSON"):
        load_library(tmp_path / "broken.json")
