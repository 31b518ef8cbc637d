"""The gait pipeline on the simulated robot: the native firmware runs the states, the simulator's
truth model (learned from the measured primitives) moves the robot. Needs the native firmware."""
from pathlib import Path

import numpy as np

from terresoro.cli import main
from terresoro.gaitlib import load_library
from terresoro.primitives import learn, read_primitives

REPO = Path(__file__).resolve().parents[2]
NS = REPO / "data" / "primitives" / "terresoro-ns.csv"


def test_tours_on_the_simulated_robot_learn_back_to_its_truth(firmware_binary, tmp_path):
    out = tmp_path / "sim-tour.csv"
    trials = 3
    assert main(["gaits", "euler", "--seed", "21", "--trials", str(trials), "--sim", "--speed", "50",
                 "--truth", str(NS), "--out-primitives", str(out), "--no-progress"]) == 0
    table = read_primitives(out)
    assert "SIMULATED" in table.comments[0]
    learned, truth = learn(table), learn(read_primitives(NS))
    # Tolerance: every learned mean within 5 standard errors of the truth's (sigma / sqrt(3)),
    # and the z-scores' RMS within 15 % of 1 (they are N(0, 1) if the tour was cut right).
    var = np.stack([truth.cov[:, i, i] for i in range(3)], axis=1)
    z = (learned.mean - truth.mean) / np.sqrt(var / trials)
    assert np.abs(z).max() < 5.0
    assert 0.85 < np.sqrt((z ** 2).mean()) < 1.15


def test_characterize_on_the_simulated_robot(firmware_binary, tmp_path, capsys):
    lib_path = tmp_path / "gaits.json"
    assert main(["gaits", "synthesize", "--primitives", str(NS), "--out", str(lib_path)]) == 0
    out = tmp_path / "char.json"
    assert main(["gaits", "characterize", "--library", str(lib_path), "--cycles", "20", "--sim", "--speed", "50",
                 "--truth", str(NS), "--out", str(out), "--no-progress"]) == 0
    lib, char = load_library(lib_path), load_library(out)
    assert char.hash == lib.hash
    assert char.provenance.startswith("CHARACTERIZED") and "simulated robot" in char.provenance
    for g, c in zip(lib.gaits, char.gaits):
        sd = np.sqrt(np.diag(c.covariance))
        # mean of 20 simulated cycles near the predicted (mean-composed) motion
        assert abs(c.dx_cm - g.dx_cm) < 5 * sd[0] / np.sqrt(20) + 0.05
        assert abs(c.dy_cm - g.dy_cm) < 5 * sd[1] / np.sqrt(20) + 0.05
