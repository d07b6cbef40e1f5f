"""The policy registries: lazy, the one source of the CLI's names, and adding a policy as documented."""

from __future__ import annotations

import inspect
import re
import subprocess
import sys
import types
from pathlib import Path

import numpy as np
import pytest

from seasar.autonomy.charging import SCHEDULERS
from seasar.autonomy.plan import PLANNERS
from seasar.autonomy.registry import Entry, PluginError, Registry, UnknownName
from seasar.autonomy.search import POLICIES

ROOT = Path(__file__).resolve().parents[2]
FAMILIES = {"--search": POLICIES, "--planner": PLANNERS, "--scheduler": SCHEDULERS}


def test_importing_the_registries_imports_no_policy_and_no_torch() -> None:
    code = (
        "import sys\n"
        "from seasar.autonomy.search import POLICIES\n"
        "from seasar.autonomy.plan import PLANNERS\n"
        "from seasar.autonomy.charging import SCHEDULERS\n"
        "import seasar.cli\n"
        "bad = [m for m in sys.modules if m == 'torch' or m.startswith(('seasar.autonomy.search.lawnmower',"
        " 'seasar.autonomy.search.learned', 'seasar.autonomy.charging.scs', 'seasar.autonomy.plan.kmeans'))]\n"
        "print(bad)\n"
    )
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60, check=True)
    assert r.stdout.strip() == "[]"


@pytest.mark.parametrize("flag", sorted(FAMILIES))
def test_the_cli_takes_its_choices_from_the_registry(flag: str, capsys: pytest.CaptureFixture) -> None:
    from seasar.cli import main

    assert main(["sitl", flag, "no-such-name"]) == 2
    err = capsys.readouterr().err
    listed = re.findall(r"'([^']+)'", err.split("choose from", 1)[1])
    assert listed == list(FAMILIES[flag].names)


def test_every_entry_builds_from_its_factory() -> None:
    """Each name's factory imports and gives an object of its family (the shipped weights included)."""
    for name in POLICIES:
        p = POLICIES.build(name, seed=1)
        assert callable(p.act) and callable(p.reset), name
    for name in SCHEDULERS:
        s = SCHEDULERS.build(name, constants=None)
        assert callable(s.plan) and callable(s.reset), name
    for name in PLANNERS:
        starts, points = np.array([[0.0, 0.0]]), np.array([[10.0, 0.0], [20.0, 0.0]])
        routes, info = PLANNERS.build(
            name, starts, points, objective="sum", seed=0, speed_m_s=5.0, dwell_s=0.0, sfs_config=None
        )
        assert sorted(routes[0]) == [0, 1] and isinstance(info, dict), name


def test_options_reach_the_factories_that_name_them() -> None:
    """An option is handed only to factories that take it, so these must take the ones callers rely on."""
    for name in SCHEDULERS:
        assert "constants" in inspect.signature(SCHEDULERS.load(name)).parameters, name
    for name in POLICIES:
        params = inspect.signature(POLICIES.load(name)).parameters
        if POLICIES.entry(name).learned:
            assert "path" in params, name
        if name == "random":
            assert "seed" in params


def widget(size: int = 1) -> dict:
    return {"size": size}


def test_unknown_names_and_options_are_errors() -> None:
    reg = Registry(
        "widget", options=("seed", "size"), entries=(Entry("a", f"{__name__}:widget", "a widget"),)
    )
    with pytest.raises(UnknownName, match=r"unknown widget 'b' \(choose from a\)"):
        reg.build("b")
    with pytest.raises(TypeError, match="unknown option"):
        reg.build("a", sise=3)  # a typo fails
    assert reg.build("a", seed=3, size=2) == {"size": 2}  # the widget takes no seed: it is not passed


def test_the_documented_example_adds_a_policy(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """The worked example of docs/architecture.md, as written there: its file and its registry line."""
    import torch

    from seasar.autonomy.envs.search_env import SearchEnv, SearchEnvConfig
    from seasar.sitl.scenario import SearchConfig

    doc = (ROOT / "docs" / "architecture.md").read_text()
    blocks = re.findall(r"```python\n(.*?)```", doc, re.S)
    module_src, line = (inspect.cleandoc(b) for b in blocks[:2])
    (tmp_path / "hold_example.py").write_text(module_src)
    monkeypatch.syspath_prepend(str(tmp_path))
    entry = eval(line.strip().rstrip(","), {"Entry": Entry, "_HERE": "x"})  # noqa: S307 - the doc's own line
    assert entry.name == "hold" and entry.factory == "x.hold:HoldPolicy"
    reg = Registry(
        "search policy",
        options=("seed", "path"),
        entries=(
            *[POLICIES.entry(n) for n in POLICIES],
            Entry("hold", "hold_example:HoldPolicy", entry.help),
        ),
    )
    env = SearchEnv(SearchEnvConfig(search=SearchConfig(episode_steps=3)), n_envs=2, seed=4)
    obs, _ = env.reset(seed=4)
    pol = reg.build("hold", seed=0)
    pol.reset(obs)
    start = obs.pos_m.clone()
    obs, *_ = env.step(pol.act(obs))
    assert torch.allclose(obs.pos_m, start)  # held: no UAV moved


# Plugins: entry points of installed distributions (docs/plugins.md) ---------------------------------------


def fake_distribution(
    site: Path,
    name: str,
    version: str,
    groups: dict[str, dict[str, str]],
    modules: dict[str, str] | None = None,
) -> Path:
    """Install by hand, into the folder ``site``, what pip leaves of a distribution: its ``.dist-info``
    (METADATA and ``entry_points.txt``, ``groups``: group -> {name: "module:attr"}) and ``modules`` (name ->
    source), so that ``importlib.metadata`` finds it once ``site`` is on the path; returns ``site``."""
    info = site / f"{name.replace('-', '_')}-{version}.dist-info"
    info.mkdir(parents=True)
    (info / "METADATA").write_text(f"Metadata-Version: 2.1\nName: {name}\nVersion: {version}\n")
    eps = "".join(
        f"[{group}]\n" + "".join(f"{k} = {v}\n" for k, v in table.items()) + "\n"
        for group, table in groups.items()
    )
    (info / "entry_points.txt").write_text(eps)
    for mod, src in (modules or {}).items():
        (site / f"{mod}.py").write_text(src)
    return site


WIDGET_GROUP = "seasar.test-widget"
PLUGIN_SRC = '''
import sys

class Gadget:
    """A gadget, from a plugin.

    More words.
    """
    def reset(self):
        pass

    def act(self):
        return "gadget"

def make_described(seed=0):
    return Gadget()

make_described.help = "from its help attribute"

def make_nothing():
    return 42

def make_failing():
    raise RuntimeError("no gadget today\\n(second line)")
'''


@pytest.fixture
def widgets(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Registry:
    """A family with a plugin group, two built-ins and a distribution ``widget-plugins 1.2`` installed in
    ``tmp_path``: a good plugin, one with a help attribute, one shadowing a built-in, one of a missing
    module, one building no widget and one whose factory raises; and, later on the path, ``later-widgets
    2.0`` with a plugin of a name the first took."""
    table = {
        "gadget": "widget_plugin_mod:Gadget",
        "described": "widget_plugin_mod:make_described",
        "a": "widget_plugin_mod:Gadget",
        "missing": "no_such_widget_module:Thing",
        "nothing": "widget_plugin_mod:make_nothing",
        "failing": "widget_plugin_mod:make_failing",
    }
    fake_distribution(
        tmp_path, "widget-plugins", "1.2", {WIDGET_GROUP: table}, {"widget_plugin_mod": PLUGIN_SRC}
    )
    later = {WIDGET_GROUP: {"gadget": "widget_plugin_mod:make_nothing"}}
    monkeypatch.syspath_prepend(str(fake_distribution(tmp_path / "later", "later-widgets", "2.0", later)))
    monkeypatch.syspath_prepend(str(tmp_path))  # before "later" on the path
    monkeypatch.delitem(sys.modules, "widget_plugin_mod", raising=False)
    reg = Registry(
        "widget",
        options=("seed",),
        entries=(Entry("a", f"{__name__}:widget", "a widget"), Entry("b", f"{__name__}:widget", "b widget")),
        group=WIDGET_GROUP,
        check=lambda built: None if callable(getattr(built, "act", None)) else "it has no act()",
    )
    reg.refresh()
    yield reg
    monkeypatch.undo()
    sys.modules.pop("widget_plugin_mod", None)
    reg.refresh()  # what other tests read: the installed plugins without this one


def test_a_plugin_joins_its_family_without_being_imported(widgets: Registry) -> None:
    assert widgets.names == ("a", "b", "gadget", "described", "missing", "nothing", "failing")
    assert widgets.entry("gadget").source == "widget-plugins 1.2"
    assert widgets.entry("a").source == "built-in"
    assert [e.name for e in widgets.plugins] == ["gadget", "described", "missing", "nothing", "failing"]
    assert "widget_plugin_mod" not in sys.modules  # names and sources are metadata
    assert widgets.build("gadget", seed=3).act() == "gadget"
    assert "widget_plugin_mod" in sys.modules


def test_a_plugin_help_is_its_factory_docstring_or_help_attribute(widgets: Registry) -> None:
    assert widgets.help("gadget") == "A gadget, from a plugin."
    assert widgets.help("described") == "from its help attribute"
    assert widgets.help("nothing") == "(no help line)"
    assert widgets.help("a") == "a widget"
    assert widgets.help_or_why("missing") == (
        "BROKEN: cannot be imported: ModuleNotFoundError: No module named 'no_such_widget_module'"
    )


def test_a_plugin_never_shadows_a_built_in(widgets: Registry) -> None:
    assert widgets.entry("a").source == "built-in"
    assert widgets.build("a", seed=1) == {"size": 1}  # the built-in's factory, not the plugin's Gadget
    assert widgets.ignored == (
        "widget plugin 'a' of widget-plugins 1.2 ignored: a built-in widget has that name",
        "widget plugin 'gadget' of later-widgets 2.0 ignored: the widget plugin of widget-plugins 1.2 has that name",
    )
    assert widgets.entry("gadget").source == "widget-plugins 1.2"  # the first on the path


def test_a_broken_plugin_is_one_line_naming_it_and_its_cause(widgets: Registry) -> None:
    who = "widget plugin '{}' (widget-plugins 1.2, {})"
    cases = {
        "missing": ("no_such_widget_module:Thing",
                    "cannot be imported: ModuleNotFoundError: No module named 'no_such_widget_module'"),
        "nothing": ("widget_plugin_mod:make_nothing", "it built a int, not a widget: it has no act()"),
        "failing": ("widget_plugin_mod:make_failing",
                    "building it failed: RuntimeError: no gadget today (second line)"),
    }  # fmt: skip
    for name, (factory, cause) in cases.items():
        with pytest.raises(PluginError) as caught:
            widgets.build(name)
        assert str(caught.value) == f"{who.format(name, factory)}: {cause}"
        assert caught.value.cause == cause and "\n" not in str(caught.value)
    assert widgets.build("b") == {"size": 1}  # the others still build


def test_a_default_is_a_built_in(widgets: Registry) -> None:
    with pytest.raises(UnknownName, match=r"unknown widget 'gadget' \(choose from a, b\)"):
        Registry(
            "widget",
            (),
            (Entry("a", "x:a", "a"), Entry("b", "x:b", "b")),
            default="gadget",
            group=WIDGET_GROUP,
        )


def test_each_family_checks_what_a_plugin_builds() -> None:
    """The shipped families' checks: a search policy has reset() and act(), a scheduler reset() and plan(),
    a planner's routes visit every waypoint once with one route per USV."""
    starts, points = np.zeros((2, 2)), np.zeros((3, 2))
    assert POLICIES.check(object()) == "it has no reset() or act() method"
    assert POLICIES.check(POLICIES.build("lma")) is None
    assert SCHEDULERS.check(types.SimpleNamespace(reset=lambda: None)) == "it has no plan() method"
    assert PLANNERS.check(([[0, 2], [1]], {}), starts, points) is None
    assert PLANNERS.check(([[0, 2], [1, 1]], {}), starts, points) == (
        "its routes do not visit each of the 3 waypoints once"
    )
    assert PLANNERS.check(([[0, 1, 2]], {}), starts, points) == "1 routes for 2 USVs"
    assert PLANNERS.check(([[0, 2], [1]], None), starts, points) == "its info is not a dict"
    assert PLANNERS.check([[0, 1, 2]], starts, points).startswith("not a pair (routes, info)")


def test_a_family_probe_builds_a_planner_on_a_tiny_problem() -> None:
    routes, info = PLANNERS.probe("greedy")
    assert sorted(i for r in routes for i in r) == [0, 1, 2] and len(routes) == 2
