"""The one session-config builder: loopback peer, no multicast, and no session made anywhere else."""

from __future__ import annotations

import argparse
import json
import re
from pathlib import Path

import pytest

from seasar.bridges.zenoh import config as zc
from seasar.sitl.scenario import ZenohConfig

ROOT = Path(__file__).resolve().parents[2]
SCANNED = ("seasar", "sitl", "autonomy", "bridges", "tests", "bench")
BUILDER = ROOT / "bridges" / "zenoh" / "config.py"
# Built from pieces so this file does not match itself.
FORBIDDEN = [
    re.compile(r"\bzenoh\s*\.\s*" + "open" + r"\s*\("),
    re.compile(r"\bzenoh\s*\.\s*" + "Config" + r"\b"),
    re.compile(r"\bfrom\s+zenoh\s+import\b[^\n]*\b(" + "open|Config" + r")\b"),
]


def test_no_session_or_config_outside_the_builder() -> None:
    offenders = []
    for top in SCANNED:
        for path in sorted((ROOT / top).rglob("*.py")):
            if path == BUILDER or ".venv" in path.parts:
                continue
            text = path.read_text(encoding="utf-8", errors="replace")
            for pat in FORBIDDEN:
                for m in pat.finditer(text):
                    line = text.count("\n", 0, m.start()) + 1
                    offenders.append(f"{path.relative_to(ROOT)}:{line}: {m.group(0)}")
    assert not offenders, "Zenoh sessions/configs must come from bridges/zenoh/config.py:\n" + "\n".join(
        offenders
    )


def _endpoints(cfg) -> list[str]:
    out = []
    for key in ("listen/endpoints", "connect/endpoints"):
        v = json.loads(cfg.get_json(key))
        out += v if isinstance(v, list) else [e for eps in v.values() for e in eps]
    return out


def test_default_is_a_loopback_peer_without_multicast() -> None:
    cfg = zc.build_config()
    assert json.loads(cfg.get_json("mode")) == "peer"
    assert json.loads(cfg.get_json("scouting/multicast/enabled")) is False
    assert json.loads(cfg.get_json("scouting/gossip/multihop")) is False
    eps = _endpoints(cfg)
    assert eps == ["tcp/127.0.0.1:0"]
    assert all(re.match(r"^tcp/127\.0\.0\.1:\d+$", e) for e in eps)
    assert zc.ZenohSettings().loopback_only


def test_router_variant() -> None:
    cfg = zc.router_config()
    assert json.loads(cfg.get_json("mode")) == "router"
    assert json.loads(cfg.get_json("scouting/multicast/enabled")) is False
    assert _endpoints(cfg) == ["tcp/127.0.0.1:7447"]


def test_connect_keeps_a_loopback_listener() -> None:
    s = zc.ZenohSettings(connect=("tcp/127.0.0.1:7447",))
    cfg = zc.build_config(s)
    assert json.loads(cfg.get_json("listen/endpoints")) == ["tcp/127.0.0.1:0"]
    assert json.loads(cfg.get_json("connect/endpoints")) == ["tcp/127.0.0.1:7447"]


def test_scenario_and_command_line() -> None:
    from seasar.cli.args import add_zenoh_arguments, zenoh_settings

    scen = ZenohConfig(connect=("tcp/10.0.0.5:7447",), listen=("tcp/10.0.0.9:0",))
    p = argparse.ArgumentParser()
    add_zenoh_arguments(p)
    s = zenoh_settings(p.parse_args([]), scen.connect, scen.listen)
    assert s.connect == ("tcp/10.0.0.5:7447",) and s.listen_endpoints == ("tcp/10.0.0.9:0",)
    assert not s.loopback_only
    args = p.parse_args(["--zenoh-connect", "tcp/192.168.1.2:7447"])
    s = zenoh_settings(args, scen.connect, scen.listen)  # the flag replaces the scenario's list
    assert s.connect == ("tcp/192.168.1.2:7447",) and s.listen_endpoints == ("tcp/10.0.0.9:0",)
    assert zenoh_settings(p.parse_args([])) == zc.ZenohSettings()


@pytest.mark.parametrize(
    "bad",
    [
        "127.0.0.1:7447",
        "tcp/127.0.0.1",
        "foo/1.2.3.4:5",
        "tcp/:",
        "tcp/127.0.0.1:99999",
        "udp/127.0.0.1:65536",
    ],
)
def test_bad_endpoints(bad: str) -> None:
    with pytest.raises(zc.EndpointError):
        zc.ZenohSettings(connect=(bad,))


def test_bad_endpoint_on_the_command_line_is_a_usage_error() -> None:
    from seasar.cli.args import UsageError, add_zenoh_arguments, zenoh_settings

    p = argparse.ArgumentParser()
    add_zenoh_arguments(p)
    # the flag's type refuses it as argparse parses (one line, exit 2) ...
    with pytest.raises(SystemExit) as e:
        p.parse_args(["--zenoh-listen", "nonsense"])
    assert e.value.code == 2
    # ... and settings built from unchecked values refuse it too
    with pytest.raises(UsageError, match="bad Zenoh endpoint 'nonsense'"):
        zenoh_settings(argparse.Namespace(zenoh_listen=["nonsense"], zenoh_connect=[]))


def test_hub_and_leaf() -> None:
    ep = zc.free_loopback_endpoint()
    assert re.match(r"^tcp/127\.0\.0\.1:\d+$", ep)
    hub, leaf = zc.hub_settings(ep), zc.leaf_settings(ep)
    assert hub.listen_endpoints == (ep,) and hub.connect == ()
    assert leaf.connect == (ep,) and leaf.listen_endpoints == ("tcp/127.0.0.1:0",)
    assert hub.loopback_only and leaf.loopback_only
