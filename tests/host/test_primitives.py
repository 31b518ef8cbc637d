"""terresoro.primitives: edge numbering, the CSV format, and the learned per-edge model."""
from pathlib import Path

import numpy as np
import pytest

from terresoro import primitives as P
from terresoro import se2

DATA = Path(__file__).resolve().parents[2] / "data" / "primitives"


def test_edge_numbering_is_a_bijection_matching_the_data_readme():
    seen = set()
    for f in range(16):
        for t in range(16):
            if f == t:
                continue
            e = P.edge_index(f, t)
            assert e == 15 * f + (t if t < f else t - 1)
            assert P.edge_states(e) == (f, t)
            seen.add(e)
    assert seen == set(range(240))
    with pytest.raises(P.PrimitivesError, match="itself"):
        P.edge_index(3, 3)
    with pytest.raises(P.PrimitivesError, match="edge"):
        P.edge_states(240)


def test_reads_measured_tables_and_learns_every_edge():
    table = P.read_primitives(DATA / "terresoro-ns.csv")
    assert len(table) == 1200 and table.trials == [1, 2, 3, 4, 5]
    model = P.learn(table)
    assert (model.count == 5).all()
    # the mean of edge 0 is the mean of its five rows
    rows = table.motion[table.edge == 0]
    np.testing.assert_allclose(model.mean[0], rows.mean(axis=0))
    np.testing.assert_allclose(model.cov[0], np.cov(rows, rowvar=False))
    # covariances are symmetric positive semi-definite
    assert np.allclose(model.cov, np.swapaxes(model.cov, 1, 2))
    assert np.linalg.eigvalsh(model.cov).min() > -1e-12


def test_two_files_concatenate_with_distinct_trials():
    both = P.read_many([DATA / "terresoro-ns.csv", DATA / "terresoro-exp2.csv"])
    assert len(both) == 2400 and both.trials == list(range(1, 11))
    assert (P.learn(both).count == 10).all()


def test_write_then_read_round_trips(tmp_path):
    table = P.read_primitives(DATA / "terresoro-exp2.csv")
    out = tmp_path / "p.csv"
    P.write_primitives(out, table)
    back = P.read_primitives(out)
    assert back.comments == table.comments
    np.testing.assert_array_equal(back.edge, table.edge)
    np.testing.assert_allclose(back.motion, table.motion, atol=1e-6)


@pytest.mark.parametrize("mutate, message", [
    (lambda l: l.replace("1,0,0,1,0000,0001", "1,5,0,1,0000,0001"), "column 'edge' is 5"),
    (lambda l: l.replace("1,0,0,1,0000,0001", "1,0,0,1,0000,0011"), "column 'to_bits'"),
    (lambda l: l.replace("-0.142981", "abc"), "column 'dx_cm' must be a finite number"),
    (lambda l: l.replace("dtheta_rad", "dtheta"), "missing column"),
    # out of any transition's reach: written in mm, or overflowing the covariances to inf
    (lambda l: l.replace("-0.142981", "-142.981"), "column 'dx_cm' is -142.981, beyond the 50 cm"),
    (lambda l: l.replace("-0.142981", "1e300"), "column 'dx_cm' is 1e\\+300"),
])
def test_bad_rows_name_file_line_and_column(tmp_path, mutate, message):
    src = (DATA / "terresoro-ns.csv").read_text()
    bad = tmp_path / "bad.csv"
    bad.write_text(mutate(src))
    with pytest.raises(P.PrimitivesError, match=message) as info:
        P.read_primitives(bad)
    assert "bad.csv" in str(info.value)


def test_missing_edge_is_refused_by_learning():
    table = P.read_primitives(DATA / "terresoro-ns.csv")
    keep = table.edge != 17
    with pytest.raises(P.PrimitivesError, match=r"1 edge\(s\) have no measurement: 17 \(1->3\)"):
        P.learn(P.PrimitivesTable(table.trial[keep], table.edge[keep], table.motion[keep]))


def test_chain_is_exact_se2_composition_and_sample_follows_the_model():
    model = P.learn(P.read_primitives(DATA / "terresoro-ns.csv"))
    states = [2, 14, 0]
    expected = se2.compose(se2.compose(model.mean[P.edge_index(2, 14)], model.mean[P.edge_index(14, 0)]),
                           model.mean[P.edge_index(0, 2)])
    np.testing.assert_allclose(model.chain(states), expected)
    np.testing.assert_allclose(model.linear_sum(states), model.mean[P.cycle_edges(states)].sum(axis=0))
    rng = np.random.default_rng(1)
    draws = model.sample(np.full(20000, 37), rng)
    np.testing.assert_allclose(draws.mean(axis=0), model.mean[37], atol=float(4 * np.sqrt(model.cov[37].diagonal().max() / 20000)))
    np.testing.assert_allclose(np.cov(draws, rowvar=False), model.cov[37], atol=float(0.05 * np.abs(model.cov[37]).max()))
    assert model.sample(37, rng).shape == (3,)
