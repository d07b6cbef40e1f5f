"""One policy choice from the command line to the agents: ``PolicyChoice`` (``autonomy/choice.py``), its
defaults from the family registries, its flags, the agents' command line and the log's metadata."""

from __future__ import annotations

import pytest

from seasar.autonomy.charging import SCHEDULERS
from seasar.autonomy.choice import PolicyChoice
from seasar.autonomy.plan import PLANNERS
from seasar.autonomy.registry import Entry, Registry, UnknownName
from seasar.autonomy.search import POLICIES
from seasar.cli import build_parser
from seasar.cli.args import policy_choice

VEHICLE = ["--vehicle", "uav/1=udpout:127.0.0.1:14600", "--hub", "tcp/127.0.0.1:7447"]


def test_the_defaults_are_the_registries() -> None:
    """Each family's default is written once, in its registry; the record, the flags and the mission
    options take it from there (the paper's trio: partitioned lawnmower, greedy routes, assignment)."""
    from seasar.mission import MissionOptions

    assert PolicyChoice() == PolicyChoice(POLICIES.default, PLANNERS.default, SCHEDULERS.default)
    assert PolicyChoice() == PolicyChoice("partitioned", "greedy", "assign")
    assert MissionOptions().policies == PolicyChoice()
    assert [(name, reg) for name, reg, _ in PolicyChoice.families()] == [
        ("search", POLICIES),
        ("planner", PLANNERS),
        ("scheduler", SCHEDULERS),
    ]


def test_a_registry_default_is_one_of_its_names() -> None:
    entries = (Entry("a", "x:a", "a"), Entry("b", "x:b", "b"))
    assert Registry("widget", (), entries).default == "a"  # none given: the first entry
    assert Registry("widget", (), entries, default="b").default == "b"
    with pytest.raises(UnknownName, match=r"unknown widget 'c' \(choose from a, b\)"):
        Registry("widget", (), entries, default="c")


@pytest.mark.parametrize("command", [["sitl"], ["agent", *VEHICLE]])
def test_the_flags_give_the_choice(command: list[str]) -> None:
    parser = build_parser(command)
    assert policy_choice(parser.parse_args(command)) == PolicyChoice()
    chosen = PolicyChoice("lma", "kmeans", "auction")
    assert policy_choice(parser.parse_args([*command, *chosen.argv()])) == chosen
    # a SAR case flies greedy information gain unless told otherwise; a flag given is kept on either
    assert policy_choice(parser.parse_args(command), sar=True) == PolicyChoice(
        "greedy_ig", "greedy", "assign"
    )
    assert policy_choice(parser.parse_args([*command, *chosen.argv()]), sar=True) == chosen
    assert policy_choice(parser.parse_args([*command, "--planner", "sfs"]), sar=True).search == "greedy_ig"


def test_a_sar_case_flies_its_default_search_and_says_so(tmp_path) -> None:  # noqa: ANN001
    """``seasar sitl`` on a SAR case without --search flies greedy_ig (its first lines name it); the paper
    scenario the partitioned lawnmower."""
    from tests.helpers import seasar_process

    for scenario, search in (("drift-piw", "greedy_ig"), ("paper", "partitioned")):
        flags = ["--scenario", scenario, "--uavs", "1", "--usvs", "1", "--duration-s", "2", "--lockstep"]
        r = seasar_process(
            "sitl", *flags, "--agents", "inproc", "--base-port", "0", "--no-log", timeout_s=120
        )
        assert r.returncode == 0, r.stderr
        assert f"({search} / greedy / assign)" in r.stdout, r.stdout


def test_a_registry_sar_default_is_one_of_its_names() -> None:
    entries = (Entry("a", "x:a", "a"), Entry("b", "x:b", "b"))
    none_given = Registry("widget", (), entries, default="b")
    assert none_given.default_for(sar=True) == "b"  # no SAR default: the default
    reg = Registry("widget", (), entries, default="a", sar_default="b")
    assert (reg.default_for(sar=False), reg.default_for(sar=True)) == ("a", "b")
    with pytest.raises(UnknownName, match=r"unknown widget 'c'"):
        Registry("widget", (), entries, sar_default="c")


def test_the_agents_command_line_and_the_log_carry_the_same_choice() -> None:
    """What the mission puts on ``seasar agent``'s command line parses back to the choice, and the log's
    ``seasar.policies`` metadata keeps its keys and order (the golden logs' metadata)."""
    chosen = PolicyChoice("greedy_ig", "sfs", "auction")
    assert chosen.argv() == ["--search", "greedy_ig", "--planner", "sfs", "--scheduler", "auction"]
    command = ["agent", *VEHICLE, *chosen.argv()]
    assert policy_choice(build_parser(command).parse_args(command)) == chosen
    assert list(chosen.as_dict().items()) == [
        ("search", "greedy_ig"),
        ("planner", "sfs"),
        ("scheduler", "auction"),
    ]
