"""One policy choice from the command line to the agents: ``PolicyChoice`` (``autonomy/choice.py``), its
defaults from the family registries, its flags, the agents' command line and the log's metadata."""

from __future__ import annotations

import sys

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
        "greedy_ig", "follow", "follow"
    )
    assert policy_choice(parser.parse_args([*command, *chosen.argv()]), sar=True) == chosen
    assert policy_choice(parser.parse_args([*command, "--planner", "sfs"]), sar=True).search == "greedy_ig"


def test_a_sar_case_flies_its_default_search_and_says_so(tmp_path) -> None:  # noqa: ANN001
    """``seasar sitl`` on a SAR case without --search flies greedy_ig (its first lines name it); the paper
    scenario the partitioned lawnmower."""
    from tests.helpers import seasar_process

    for scenario, trio in (
        ("drift-piw", "greedy_ig / follow / follow"),
        ("paper", "partitioned / greedy / assign"),
    ):
        flags = ["--scenario", scenario, "--uavs", "1", "--usvs", "1", "--duration-s", "2", "--lockstep"]
        r = seasar_process(
            "sitl", *flags, "--agents", "inproc", "--base-port", "0", "--no-log", timeout_s=120
        )
        assert r.returncode == 0, r.stderr
        assert f"({trio})" in r.stdout, r.stdout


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


PLUGIN_SRC = '''
class Hover:
    """Every UAV stays where it is (a plugin)."""

    built = 0

    def __init__(self):
        Hover.built += 1

    def reset(self, obs):
        pass

    def act(self, obs):
        return obs.pos_m.clone()


def not_a_policy(seed=0):
    return "hover"
'''


@pytest.fixture
def search_plugins(tmp_path, monkeypatch):  # noqa: ANN001, ANN201
    """The search registry with the distribution ``hover-plugins 0.3`` installed in ``tmp_path``: ``hover``
    (a policy), ``broken`` (a missing module) and ``notapolicy`` (builds a string)."""
    from tests.unit.test_registry import fake_distribution

    table = {
        "hover": "hover_plugin:Hover",
        "broken": "no_such_hover:Hover",
        "notapolicy": "hover_plugin:not_a_policy",
    }
    fake_distribution(
        tmp_path, "hover-plugins", "0.3", {"seasar.search": table}, {"hover_plugin": PLUGIN_SRC}
    )
    monkeypatch.syspath_prepend(str(tmp_path))
    POLICIES.refresh()
    yield POLICIES
    monkeypatch.undo()
    sys.modules.pop("hover_plugin", None)
    POLICIES.refresh()


def test_a_plugin_is_a_choice_and_is_built_once_before_the_mission(search_plugins) -> None:  # noqa: ANN001
    import importlib

    command = ["sitl", "--search", "hover"]
    assert policy_choice(build_parser(command).parse_args(command)) == PolicyChoice(search="hover")
    assert importlib.import_module("hover_plugin").Hover.built == 1  # probed: it imports and is a policy
    assert search_plugins.entry("hover").source == "hover-plugins 0.3"


@pytest.mark.parametrize(
    ("name", "cause"),
    [
        ("broken", "(hover-plugins 0.3, no_such_hover:Hover): cannot be imported: ModuleNotFoundError: "
                   "No module named 'no_such_hover'"),
        ("notapolicy", "(hover-plugins 0.3, hover_plugin:not_a_policy): it built a str, not a search policy: "
                       "it has no reset() or act() method"),
    ],
)  # fmt: skip
def test_a_broken_plugin_is_one_line_from_the_command(search_plugins, name: str, cause: str) -> None:  # noqa: ANN001
    from seasar.cli.args import UsageError

    command = ["sitl", "--search", name]
    with pytest.raises(UsageError) as caught:
        policy_choice(build_parser(command).parse_args(command))
    assert str(caught.value) == f"--search {name}: search policy plugin {name!r} {cause}"
    command = ["sitl", "--search", "lma"]  # the others are untouched
    assert policy_choice(build_parser(command).parse_args(command)).search == "lma"


def test_an_agent_process_stops_with_one_line_when_a_plugin_fails(monkeypatch, capsys) -> None:  # noqa: ANN001
    """Where the brains build their policies (``launch.run_agents``): a plugin that fails there (a planner
    at a replan, say) ends the agent process with one line and exit code 2, not a traceback."""
    import signal

    from seasar.autonomy.agents import launch
    from seasar.autonomy.registry import PluginError
    from seasar.sitl.scenario import load_scenario

    def fail(*args: object) -> None:
        raise PluginError("planner plugin 'p' (p-dist 1.0, p:plan)", "building it failed: KeyError: 3")

    monkeypatch.setattr(signal, "signal", lambda *args: None)  # the test process keeps its handlers
    monkeypatch.setattr(launch, "_run", fail)
    code = launch.run_agents(load_scenario("paper"), [], "tcp/127.0.0.1:7447", PolicyChoice(), True)
    assert code == 2
    assert capsys.readouterr().err == (
        "seasar agent: error: planner plugin 'p' (p-dist 1.0, p:plan): building it failed: KeyError: 3\n"
    )
