"""Table 2 by simulation: the paper's shape holds, the simulation agrees with its exact expectation, and
``seasar uncertainty`` prints it beside the paper's values."""

from __future__ import annotations

import json

import numpy as np
import pytest

from seasar.autonomy import uncertainty as unc
from seasar.cli import main


@pytest.fixture(scope="module")
def table() -> np.ndarray:
    return unc.uncertainty_table()


def test_shape_of_table2(table: np.ndarray) -> None:
    assert table.shape == (5, 5)
    assert unc.shape_violations(table) == []
    assert table[0, 4] == 1.0  # d = f = 0.5: no information, P stays 0.5 exactly
    assert np.unravel_index(np.argmin(table), table.shape) == (4, 0)


def test_close_to_the_paper(table: np.ndarray) -> None:
    err = table - unc.PAPER_TABLE2
    assert np.sqrt((err**2).mean()) < 0.03
    assert np.abs(err).max() < 0.08


def test_simulation_matches_the_exact_expectation(table: np.ndarray) -> None:
    density = 12 / 100**2
    exact = np.array(
        [[unc.expected_uncertainty(d, f, 2, density) for f in unc.F_VALUES] for d in unc.D_VALUES]
    )
    np.testing.assert_allclose(table, exact, atol=0.01)


def test_every_cell_is_seen_once_per_pass() -> None:
    for n_cells, half in [(100, 1), (99, 1), (10, 2), (7, 0)]:
        idx, valid = unc.one_pass(n_cells, 100.0, half)
        counts = np.zeros((n_cells, n_cells), int)
        np.add.at(counts, (idx[valid][:, 0], idx[valid][:, 1]), 1)
        assert (counts == 1).all(), (n_cells, half)


def test_shape_checker_catches_a_broken_table() -> None:
    bad = unc.PAPER_TABLE2.copy()
    bad[2, 2] = 0.2
    assert unc.shape_violations(bad)
    assert unc.shape_violations(unc.PAPER_TABLE2) == []


def test_cli_prints_both_tables(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["uncertainty", "--replicas", "1"]) == 0
    out = capsys.readouterr().out
    assert "(0.305)" in out and "(0.832)" in out and "shape holds" in out
    assert main(["uncertainty", "--replicas", "1", "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["paper"][4][0] == 0.305 and doc["shape_violations"] == []
    # The simulated table against the exact expectation (2 passes, 12 targets on 100 x 100 cells); at
    # d = f = 0.5 a look carries no information: P stays 0.5, one bit per cell.
    assert doc["simulated"][0][4] == 1.0
    exact = [[unc.expected_uncertainty(d, f, 2, 12 / 100**2) for f in doc["f"]] for d in doc["d"]]
    assert np.allclose(doc["simulated"], exact, atol=0.02)
    assert main(["uncertainty", "--passes", "0"]) == 2
