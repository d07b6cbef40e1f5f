"""The secured fleet across three hosts (Linux network namespaces) flies the messages of the open one-host run.

Host 1 runs ``seasar router`` (TLS, mutual authentication, the fleet's access-control policy) and
``seasar sitl --agents none`` (the fleet, a TLS client of the router, recording the run); host 2 the UAV
agents, host 3 the USV agent, each a TLS client of the router with its vehicle's certificate, each signing
its MAVLink. The hosts are namespaces this test makes, linked to host 1 by one veth pair each, with
addresses of their own; it removes them at the end. Needs root (``ip netns``); skipped otherwise.
"""

from __future__ import annotations

import dataclasses
import os
import re
import shutil
import subprocess
import sys
import time
from collections import defaultdict
from pathlib import Path

import pytest

from seasar.bridges.mcap_io import LogReader
from seasar.bridges.security import export_role, init_keys
from seasar.bridges.zenoh.codecs import LinkStatus
from seasar.sitl.scenario import load_scenario, save_scenario

NET2, NET3 = "10.231.12", "10.231.13"  # host 1 is .1 on both links; hosts 2 and 3 are .2
DURATION_S = 300.0


def _by_topic(path: Path) -> dict[str, list[tuple[int, bytes]]]:
    out: dict[str, list[tuple[int, bytes]]] = defaultdict(list)
    for m in LogReader(path).messages():
        out[m.topic].append((m.log_time_ns, bytes(m.data)))
    return out


def _seasar(*args: str) -> list[str]:
    return [sys.executable, "-m", "seasar", *args]


@pytest.fixture(scope="module")
def case(tmp_path_factory: pytest.TempPathFactory) -> dict:
    """The scenario file, the keys (router reachable on both links) and the open one-host run's log."""
    d = tmp_path_factory.mktemp("multihost")
    sc = load_scenario("paper").with_fleet(2, 1)
    sc = dataclasses.replace(sc, seed=4, time=dataclasses.replace(sc.time, duration_s=DURATION_S))
    scen = save_scenario(sc, d / "scenario.toml", "multi-host test: 2 UAVs, 1 USV, seed 4, 300 s")
    keys = d / "keys"
    init_keys(keys, [("uav", 1), ("uav", 2), ("usv", 101)], hosts=(f"{NET2}.1", f"{NET3}.1"))
    ref = d / "open.mcap"
    flags = "--lockstep --agents 2 --base-port 0".split()
    cmd = _seasar("sitl", "--scenario", str(scen), *flags, "--log", str(ref), "--quiet")
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr[-3000:]
    return {"dir": d, "scenario": scen, "keys": keys, "open": _by_topic(ref)}


def _same_messages(open_run: dict, secured: dict) -> None:
    """Every topic of the open run carries the same messages in the secured one; the secured run adds only
    its vehicles' link counts (transport metadata), which show nothing refused."""
    assert sum(map(len, open_run.values())) > 1000
    extra = set(secured) - set(open_run)
    assert extra and all(re.fullmatch(r"sar/sim/(uav|usv)/\d+/link", k) for k in extra), extra
    assert set(open_run) <= set(secured)
    for k in open_run:
        assert open_run[k] == secured[k], f"{k} differs"
    for k in extra:
        last = LinkStatus.decode(secured[k][-1][1])
        assert last.accepted > 0 and last.refused == 0, last


def test_the_secured_one_host_mission_flies_the_open_ones_messages(case: dict, tmp_path: Path) -> None:
    log = tmp_path / "secured.mcap"
    flags = "--lockstep --agents 2 --base-port 0".split()
    cmd = _seasar("sitl", "--scenario", str(case["scenario"]), *flags, "--keys", str(case["keys"]))
    r = subprocess.run([*cmd, "--log", str(log), "--quiet"], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr[-3000:]
    _same_messages(case["open"], _by_topic(log))


def _netns_usable() -> str | None:
    if os.geteuid() != 0:
        return "needs root for ip netns"
    if shutil.which("ip") is None:
        return "needs iproute2 (ip)"
    probe = f"sstprobe{os.getpid()}"
    r = subprocess.run(["ip", "netns", "add", probe], capture_output=True, text=True)
    if r.returncode != 0:
        return f"ip netns add failed: {r.stderr.strip()}"
    subprocess.run(["ip", "netns", "del", probe], capture_output=True)
    return None


class Hosts:
    """Three namespaces: h1 linked to h2 (NET2) and to h3 (NET3) by a veth pair each."""

    def __init__(self) -> None:
        self.p = f"sst{os.getpid() % 100000}"
        self.made: list[str] = []

    def ns(self, i: int) -> str:
        return f"{self.p}h{i}"

    def _ip(self, *args: str) -> None:
        subprocess.run(["ip", *args], check=True, capture_output=True, timeout=10)

    def up(self) -> None:
        for i in (1, 2, 3):
            self._ip("netns", "add", self.ns(i))
            self.made.append(self.ns(i))
            self._ip("-n", self.ns(i), "link", "set", "lo", "up")
        for i, net in ((2, NET2), (3, NET3)):
            a, b = f"{self.p}a{i}", f"{self.p}b{i}"
            self._ip(
                "link", "add", a, "netns", self.ns(1), "type", "veth", "peer", "name", b, "netns", self.ns(i)
            )
            self._ip("-n", self.ns(1), "addr", "add", f"{net}.1/24", "dev", a)
            self._ip("-n", self.ns(i), "addr", "add", f"{net}.2/24", "dev", b)
            self._ip("-n", self.ns(1), "link", "set", a, "up")
            self._ip("-n", self.ns(i), "link", "set", b, "up")

    def run(self, i: int, cmd: list[str], log: Path) -> subprocess.Popen:
        f = log.open("w")
        env = dict(os.environ, PYTHONUNBUFFERED="1")
        return subprocess.Popen(
            ["ip", "netns", "exec", self.ns(i), *cmd],
            stdout=f,
            stderr=subprocess.STDOUT,
            stdin=subprocess.DEVNULL,
            env=env,
        )

    def down(self) -> None:
        for n in self.made:  # deleting a namespace removes its veth ends (and so the pairs)
            subprocess.run(["ip", "netns", "del", n], capture_output=True, timeout=10)


def _wait_for(path: Path, text: str, proc: subprocess.Popen, timeout_s: float) -> None:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if text in path.read_text():
            return
        if proc.poll() is not None:
            break
        time.sleep(0.1)
    raise AssertionError(f"no {text!r} from {path.name}:\n{path.read_text()[-3000:]}")


@pytest.mark.skipif(_netns_usable() is not None, reason=str(_netns_usable()))
def test_three_hosts_with_signing_mtls_and_the_acl_fly_the_open_one_host_messages(case: dict) -> None:
    d, scen = case["dir"], str(case["scenario"])
    # each host gets its own folder with only what it runs (seasar keys export)
    host_keys = {1: ("router", "fleet"), 2: ("uav-1", "uav-2"), 3: ("usv-101",)}
    for h, roles in host_keys.items():
        export_role(case["keys"], roles, d / f"host{h}-keys")
    keys1, keys2, keys3 = (str(d / f"host{h}-keys") for h in (1, 2, 3))
    hosts = Hosts()
    procs: list[subprocess.Popen] = []
    log = d / "three-hosts.mcap"
    router = f"tls/{NET2}.1:7447"
    try:
        hosts.up()
        cmd = _seasar("router", "--keys", keys1, "--scenario", scen, "--listen", "tls/0.0.0.0:7447")
        procs.append(hosts.run(1, cmd, d / "router.log"))
        _wait_for(d / "router.log", "listening on", procs[-1], 30)
        flags = "--agents none --lockstep --lockstep-peers 3".split()
        net = ["--zenoh-connect", router, *"--bind 0.0.0.0 --base-port 14600".split()]
        cmd = _seasar("sitl", "--scenario", scen, "--keys", keys1, *flags, *net, "--log", str(log))
        fleet = hosts.run(1, cmd, d / "fleet.log")
        procs.append(fleet)
        _wait_for(d / "fleet.log", "Zenoh hub", fleet, 30)
        uavs = ["--vehicle", f"uav/1=udpout:{NET2}.1:14600", "--vehicle", f"uav/2=udpout:{NET2}.1:14601"]
        cmd = _seasar("agent", "--scenario", scen, "--lockstep", "--keys", keys2, "--hub", router, *uavs)
        procs.append(hosts.run(2, cmd, d / "uav-agents.log"))
        usv = ["--hub", f"tls/{NET3}.1:7447", "--vehicle", f"usv/101=udpout:{NET3}.1:14700"]
        cmd = _seasar("agent", "--scenario", scen, "--lockstep", "--keys", keys3, *usv)
        procs.append(hosts.run(3, cmd, d / "usv-agent.log"))
        rc = fleet.wait(240)
        assert rc == 0, (d / "fleet.log").read_text()[-3000:]
    finally:
        for p in procs:
            if p.poll() is None:
                p.terminate()
        for p in procs:
            try:
                p.wait(10)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait(5)
        hosts.down()
    left = subprocess.run(["ip", "netns", "list"], capture_output=True, text=True).stdout
    assert hosts.p not in left  # nothing of the test's hosts stays behind
    text = (d / "fleet.log").read_text()
    assert "agents: none" in text and f"Zenoh hub {router}" in text
    _same_messages(case["open"], _by_topic(log))
