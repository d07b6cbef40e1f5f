"""``seasar eval endurance``'s arithmetic on hand-made per-seed figures, its input parsing and its one-line
errors (the flown runs are in tests/integration/test_eval_endurance.py)."""

from __future__ import annotations

import pytest

from seasar.cli import main
from seasar.evals.endurance import (
    Run,
    below_s,
    compare,
    gap_share,
    paired,
    parse_seeds,
    parse_stacks,
    parse_worlds,
)

KNOWN = {"search": ["greedy_ig", "lma"], "planner": ["greedy", "follow"], "scheduler": ["assign", "follow"]}


def _run(seed: int, pos2h: float, found: int = 1, lowest: float = 25.0, below: float = 0.0) -> Run:
    return Run(seed=seed, pos={"1h": pos2h / 2, "2h": pos2h, "end": pos2h}, survivors=4, found_alive=found,
               searching_h=1.0, transit_h=0.5, charging_h=0.25, waiting_h=0.0, lowest_wh=lowest,
               below_eth_s=below)  # fmt: skip


def test_paired_interval_matches_a_hand_worked_t_interval() -> None:
    # differences 0.02, 0.04, 0.06: mean 0.04, sd 0.02, t(0.975, 2) = 4.302653, half = 4.302653 * 0.02 / sqrt 3
    a = [_run(1, 0.70), _run(2, 0.80), _run(3, 0.60)]
    b = [_run(1, 0.72), _run(2, 0.84), _run(3, 0.66)]
    d = paired(a, b)
    mean, lo, hi = d["pos_2h"]
    assert mean == pytest.approx(0.04)
    assert lo == pytest.approx(0.04 - 0.0496828, abs=1e-6) and hi == pytest.approx(0.04 + 0.0496828, abs=1e-6)
    assert d["pos_1h"][0] == pytest.approx(0.02)
    assert d["charging_h"] == pytest.approx([0.0, 0.0, 0.0])


def test_paired_uses_only_seeds_both_have() -> None:
    a = [_run(1, 0.5), _run(2, 0.6), _run(3, 0.9)]
    b = [_run(1, 0.6), _run(2, 0.8)]  # seed 3 missing: its 0.9 must not enter
    assert paired(a, b)["pos_2h"][0] == pytest.approx(0.15)


def test_gap_share_hand_worked() -> None:
    # reference 0.80, 0.78; bound 0.92, 0.90 (gap 0.12); stack 0.86, 0.84 (+0.06): half the gap
    assert gap_share([0.80, 0.78], [0.92, 0.90], [0.86, 0.84]) == pytest.approx(0.5)
    assert gap_share([0.80, 0.78], [0.92, 0.90], [0.77, 0.75]) == pytest.approx(-0.25)
    assert gap_share([0.80, 0.80], [0.80, 0.79], [0.9, 0.9]) is None  # no gap to close


def test_compare_reports_paired_rows_and_the_gap_share() -> None:
    a, b = "greedy_ig/greedy/assign", "greedy_ig/follow/follow"
    runs = {
        ("usv", a): [_run(1, 0.80), _run(2, 0.78)],
        ("usv", b): [_run(1, 0.89), _run(2, 0.87, found=3)],
        ("instant_swap", a): [_run(1, 0.92), _run(2, 0.90)],
        ("instant_swap", b): [_run(1, 0.93), _run(2, 0.91)],
    }
    res = compare(runs, [a, b], ["usv", "instant_swap"])
    assert set(res["worlds"]) == {"usv", "instant_swap"}
    assert set(res["worlds"]["usv"]["paired"]) == {f"{b} - {a}"}
    assert res["worlds"]["usv"]["stacks"][b]["pos_2h"] == pytest.approx(0.88)
    assert res["worlds"]["usv"]["stacks"][b]["found_alive"] == pytest.approx(2.0)
    assert res["worlds"]["usv"]["stacks"][b]["per_seed"]["2"]["found_alive"] == 3
    assert res["worlds"]["usv"]["stacks"][b]["per_seed"]["1"]["pos_2h"] == pytest.approx(0.89)
    assert res["worlds"]["usv"]["paired"][f"{b} - {a}"]["found_alive"][0] == pytest.approx(1.0)
    assert res["gap_share"]["stacks"][b]["pos_2h"] == pytest.approx(0.75)  # +0.09 of a 0.12 gap
    assert res["gap_share"]["stacks"][b]["pos_1h"] == pytest.approx(0.75)


def test_compare_without_the_bound_has_no_gap_share() -> None:
    runs = {("usv", "x/y/z"): [_run(1, 0.5), _run(2, 0.6)], ("usv", "x/y/w"): [_run(1, 0.5), _run(2, 0.7)]}
    assert "gap_share" not in compare(runs, ["x/y/z", "x/y/w"], ["usv"])


def test_summary_keeps_the_lowest_battery_and_sums_time_below() -> None:
    runs = {("usv", "s"): [_run(1, 0.5, lowest=22.0, below=10.0), _run(2, 0.6, lowest=19.0, below=5.0)]}
    row = compare(runs, ["s"], ["usv"])["worlds"]["usv"]["stacks"]["s"]
    assert row["lowest_wh"] == 19.0 and row["below_eth_s"] == 15.0 and row["survivors"] == 8


def test_below_holds_each_sample_until_the_next() -> None:
    # below 19.5 from t=10 (18.0) to t=30 (the next sample, 20.0): 20 s; the last sample ends the track
    assert below_s([0.0, 10.0, 20.0, 30.0, 40.0], [30.0, 18.0, 19.0, 20.0, 10.0], 19.5) == pytest.approx(20.0)
    assert below_s([5.0], [1.0], 19.5) == 0.0


def test_parse_seeds() -> None:
    assert parse_seeds("4-6") == [4, 5, 6]
    assert parse_seeds("3", first_seed=10) == [10, 11, 12]
    assert parse_seeds("1,3,5-6") == [1, 3, 5, 6]
    for bad in ("6-4", "a-b", "0", "1-"):
        with pytest.raises(ValueError, match="--seeds"):
            parse_seeds(bad)


def test_parse_stacks_and_worlds() -> None:
    assert parse_stacks("greedy_ig/greedy/assign, lma/follow/follow", KNOWN) == [
        ("greedy_ig", "greedy", "assign"),
        ("lma", "follow", "follow"),
    ]
    with pytest.raises(ValueError, match="unknown planner 'nope'"):
        parse_stacks("greedy_ig/nope/assign", KNOWN)
    with pytest.raises(ValueError, match="expected search/planner/scheduler"):
        parse_stacks("greedy_ig/greedy", KNOWN)
    with pytest.raises(ValueError, match="given twice"):
        parse_stacks("lma/greedy/assign,lma/greedy/assign", KNOWN)
    assert parse_worlds("usv,instant_swap") == ["usv", "instant_swap"]
    with pytest.raises(ValueError, match="unknown world 'moon'"):
        parse_worlds("usv,moon")


@pytest.mark.parametrize(
    ("argv", "needle"),
    [
        (["--seeds", "1"], "at least two seeds"),
        (["--seeds", "5-3"], "--seeds: the range '5-3' is empty"),
        (["--stacks", "greedy_ig/warp/assign"], "unknown planner 'warp'"),
        (["--stacks", "greedy_ig/greedy"], "expected search/planner/scheduler"),
        (["--worlds", "usv,moon"], "unknown world 'moon'"),
        (["--scenario", "paper"], "the scenario has no [sar] case"),
        (["--scenario", "no-such-case"], "--scenario"),
        (["--duration-s", "-5"], "--duration-s"),
        (["--uavs", "0"], "--uavs must be >= 1"),
    ],
)
def test_bad_input_is_one_line(capsys: pytest.CaptureFixture, argv: list[str], needle: str) -> None:
    assert main(["eval", "endurance", *argv]) == 2
    err = capsys.readouterr().err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in err and "error:" in lines[0], err
    assert needle in lines[0]


def test_help_lists_the_command(capsys: pytest.CaptureFixture) -> None:
    assert main(["eval", "--help"]) == 0  # the group's help formats this command's line (no stray %)
    assert "endurance" in capsys.readouterr().out
    assert main(["eval", "endurance", "--help"]) == 0
    assert "--stacks" in capsys.readouterr().out
