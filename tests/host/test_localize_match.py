"""The localizer's marker-to-blob correspondence (nearest pairs first, within the gate, each blob
at most once): cases worked by hand."""
import numpy as np

from terresoro.localize.localizer import _greedy_match


def test_each_blob_goes_to_one_marker_only():
    # Two predicted markers 1 cm apart, one blob between them nearer the first: the second
    # marker (hidden, say) must stay unmatched rather than share the blob.
    expected = np.array([[0.0, 0.0], [1.0, 0.0]])
    blobs = np.array([[0.4, 0.0]])
    assert _greedy_match(expected, blobs, gate=2.0) == {0: 0}


def test_nearest_pairs_are_taken_first():
    # Marker 0 is nearest blob 1 (0.1) and marker 1 nearest blob 1 too (0.3): the closer pair
    # wins and marker 1 takes the other blob.
    expected = np.array([[0.0, 0.0], [0.4, 0.0]])
    blobs = np.array([[1.5, 0.0], [0.1, 0.0]])
    assert _greedy_match(expected, blobs, gate=2.0) == {0: 1, 1: 0}


def test_a_blob_beyond_the_gate_is_never_matched():
    expected = np.array([[0.0, 0.0], [5.0, 0.0]])
    blobs = np.array([[0.1, 0.0], [50.0, 0.0]])
    assert _greedy_match(expected, blobs, gate=2.0) == {0: 0}
