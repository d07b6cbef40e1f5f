"""A secured deployment (issue 18): keys, MAVLink 2 signing on a running fleet, Zenoh over mTLS with the ACL.

Each attack of docs/security.md is a test here; the three-host run is tests/integration/test_multihost.py.
"""

from __future__ import annotations

import hashlib
import os
import stat
import subprocess
import sys
import threading
import time
from collections import defaultdict
from pathlib import Path

import pytest

from seasar.bridges.mavlink import MavlinkUdp, Signing, mav, pack
from seasar.bridges.mavlink_client import MavlinkClientError, VehicleClient, Waypoint
from seasar.bridges.mcap_io import LogReader
from seasar.bridges.security import Keystore, KeystoreError, init_keys
from seasar.bridges.zenoh.codecs import LinkStatus
from seasar.bridges.zenoh.config import (
    Tls,
    ZenohSettings,
    fleet_acl,
    free_loopback_endpoint,
    open_raw,
    role_tls,
)
from tests.helpers import MAVPROXY, run_mavproxy

FLEET = [("uav", 1), ("uav", 2), ("usv", 101)]


@pytest.fixture(scope="module")
def keydir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    d = tmp_path_factory.mktemp("keys") / "deploy"
    init_keys(d, FLEET, passphrase="seasar-test-passphrase")
    return d


def _seasar(*args: str, timeout_s: float = 120) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "seasar", *args], capture_output=True, text=True,
                          timeout=timeout_s, env=dict(os.environ, PYTHONUNBUFFERED="1"))  # fmt: skip


# Keys ------------------------------------------------------------------------------------------------------


def test_keys_init_writes_private_files_and_show_prints_no_secret(tmp_path: Path) -> None:
    d = tmp_path / "k"
    r = _seasar("keys", "init", str(d), "--uavs", "2", "--usvs", "1", "--host", "10.0.0.7")
    assert r.returncode == 0, r.stderr
    names = {p.name for p in d.iterdir()}
    roles = ["router", "fleet", "recorder", "gcs", "uav-1", "uav-2", "usv-101"]
    assert names == {"ca.pem", "ca.key", "mavlink.key", "mavlink.passphrase"} | {
        f"{r}.{x}" for r in roles for x in ("pem", "key")
    }
    assert stat.S_IMODE(d.stat().st_mode) == 0o700
    assert all(stat.S_IMODE(p.stat().st_mode) == 0o600 for p in d.iterdir())
    ks = Keystore(d)
    secret = ks.mavlink_key()
    phrase = (d / "mavlink.passphrase").read_text().strip()
    assert secret == hashlib.sha256(phrase.encode()).digest()  # what MAVProxy's "signing key" derives
    shown = _seasar("keys", "show", str(d))
    assert shown.returncode == 0, shown.stderr
    out = shown.stdout + r.stdout
    assert phrase not in out and secret.hex() not in out and secret.hex()[:12] not in out
    assert "10.0.0.7" in shown.stdout and "usv-101" in shown.stdout
    again = _seasar("keys", "init", str(d))
    assert again.returncode == 2 and "already holds keys" in again.stderr and "Traceback" not in again.stderr
    rotated = _seasar("keys", "init", str(d), "--uavs", "2", "--usvs", "1", "--force")
    assert rotated.returncode == 0 and Keystore(d).mavlink_key() != secret


def test_a_broken_key_folder_is_one_line(tmp_path: Path) -> None:
    d = tmp_path / "k"
    init_keys(d, [("uav", 1)])
    (d / "mavlink.key").write_bytes(b"too short")
    with pytest.raises(KeystoreError, match="holds 9 bytes"):
        Keystore(d).mavlink_key()
    r = _seasar("sitl", "--keys", str(d), "--agents", "none", "--no-log", "--duration-s", "1")
    assert r.returncode == 2 and "holds 9 bytes" in r.stderr and "Traceback" not in r.stderr
    r = _seasar("agent", "--keys", str(tmp_path / "nowhere"), "--hub", "tls/127.0.0.1:7447",
                "--vehicle", "uav/1=udpout:127.0.0.1:14600")  # fmt: skip
    assert r.returncode == 2 and "no key folder" in r.stderr


# MAVLink signing on a running fleet --------------------------------------------------------------------------


def _heartbeat(c: VehicleClient) -> object:
    return c.wait(lambda m: m.get_srcComponent() == 1, 5, types=("HEARTBEAT",))


def test_unsigned_wrong_key_and_replayed_commands_change_nothing_and_are_counted(
    sitl, keydir: Path, tmp_path
):
    """ARM, a mode change and a mission upload from a sender without the key, with another key, and replayed
    from a capture are never acted on or answered; the signed ground station flies on, even after a
    forged frame with its ids and a huge timestamp. The refusals are counted in SYS_STATUS and in the log."""
    log = tmp_path / "secured.mcap"
    s = sitl("--uavs", "1", "--usvs", "0", "--seed", "2", "--speedup", "5", "--duration-s", "3000",
             "--keys", str(keydir), "--agents", "none", "--log", str(log))  # fmt: skip
    addr = s.vehicles["uav/1"]
    key = Keystore(keydir).mavlink_key()
    gcs = VehicleClient(addr, signing_key=key)
    unsigned = VehicleClient(addr)
    wrong = VehicleClient(addr, signing_key=hashlib.sha256(b"not the key").digest())
    raw = MavlinkUdp(255, 190, remote=gcs.remote)  # sends captured bytes as they are
    try:
        gcs.connect()
        assert gcs.mode_name() != "GUIDED"
        for bad in (unsigned, wrong):
            bad.target_system = 1  # it never hears the vehicle, so it cannot learn it
            with pytest.raises(MavlinkClientError):
                bad.command(mav.MAV_CMD_COMPONENT_ARM_DISARM, 1, timeout_s=1.0)
            with pytest.raises(MavlinkClientError):
                bad.set_mode("GUIDED", timeout_s=1.0)
            with pytest.raises(MavlinkClientError):
                bad.upload_mission([Waypoint(35.95, 120.85, 30.0)], timeout_s=1.0)
            assert bad.latest == {} and bad.link.stats.rx_msgs == 0  # never answered, not even a heartbeat
        hb = _heartbeat(gcs)
        assert not hb.base_mode & mav.MAV_MODE_FLAG_SAFETY_ARMED and gcs.mode_name() != "GUIDED"
        assert gcs.download_mission() == []

        # A genuine signed ARM (signed with the key, as the ground station would), captured off the air...
        gcs.set_mode("GUIDED")
        capture = Signing(key).sign(pack(gcs.link.mav.command_long_encode(
            1, 1, mav.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0), gcs.link.mav))  # fmt: skip
        raw.sock.sendto(capture, gcs.remote)
        gcs.wait(lambda m: m.get_srcComponent() == 1 and m.base_mode & mav.MAV_MODE_FLAG_SAFETY_ARMED, 5,
                 types=("HEARTBEAT",))  # fmt: skip
        gcs.disarm(force=True)
        # ... replayed: refused
        raw.sock.sendto(capture, gcs.remote)
        time.sleep(1.0)
        assert not _heartbeat(gcs).base_mode & mav.MAV_MODE_FLAG_SAFETY_ARMED

        # A forged frame with the ground station's ids, link 0 and a huge timestamp, signature made up:
        forged = bytearray(Signing(key).sign(pack(gcs.link.mav.command_long_encode(
            1, 1, mav.MAV_CMD_DO_SET_MODE, 0, 1, 5, 0, 0, 0, 0, 0), gcs.link.mav)))  # fmt: skip
        forged[-12:] = (2**48 - 2).to_bytes(6, "little") + b"\x00" * 6
        raw.sock.sendto(bytes(forged), gcs.remote)
        time.sleep(0.5)
        gcs.set_mode("LOITER")  # still accepted: the forgery did not lock the ground station out
        gcs.set_mode("GUIDED")
        st = gcs.wait(lambda m: m.errors_comm >= 8, 15, types=("SYS_STATUS",))
        assert st.errors_comm >= 8
    finally:
        for c in (gcs, unsigned, wrong, raw):
            c.close()
    assert s.stop() in (0, 130)
    links = [LinkStatus.decode(m.data) for m in LogReader(log).messages() if m.topic == "sar/sim/uav/1/link"]
    assert links, "the secured run logs its link counts"
    last = links[-1]
    # arm, mode and mission count from each bad client (each tried once: no answer, no retry), the forged
    # frame as a bad signature, the capture replayed
    assert last.unsigned >= 3 and last.bad_signature >= 4 and last.replayed >= 1, last
    assert last.accepted > 0
    raw_log = log.read_bytes()
    assert key not in raw_log and key.hex().encode() not in raw_log  # no secret in the log


@pytest.mark.skipif(MAVPROXY is None, reason="MAVProxy is installed by the [dev] extra")
def test_mavproxy_with_the_passphrase_flies_a_signed_vehicle(sitl, keydir: Path, tmp_path: Path) -> None:
    s = sitl("--uavs", "1", "--usvs", "0", "--seed", "2", "--speedup", "1", "--duration-s", "600",
             "--keys", str(keydir))  # fmt: skip
    phrase = (keydir / "mavlink.passphrase").read_text().strip()
    script = [(2.0, f"signing key {phrase}"), (4.0, "mode GUIDED"), (2.0, "arm throttle"),
              (2.0, "status HEARTBEAT"), (1.0, "exit")]  # fmt: skip
    out = run_mavproxy(s.vehicles["uav/1"], "mode,arm,signing", script, tmp_path)
    assert "Detected vehicle 1:1" in out
    assert "COMPONENT_ARM_DISARM: ACCEPTED" in out
    assert "GUIDED>" in out


# Zenoh over mTLS with the access-control policy ----------------------------------------------------------------


@pytest.fixture(scope="module")
def router(keydir: Path):
    ep = free_loopback_endpoint().replace("tcp/", "tls/")
    r = open_raw(
        ZenohSettings("router", (), (ep,), tls=role_tls(str(keydir), "router"), acl=fleet_acl(FLEET))
    )
    yield r, ep
    r.close()


def _client(ep: str, keydir: Path, role: str):  # noqa: ANN202
    return open_raw(ZenohSettings("client", (ep,), tls=role_tls(str(keydir), role)))


class _Heard:
    def __init__(self, session, *exprs: str) -> None:  # noqa: ANN001
        self.keys: dict[str, list[bytes]] = defaultdict(list)
        self._lock = threading.Lock()
        self.subs = [session.declare_subscriber(e, self._on) for e in exprs]

    def _on(self, sample) -> None:  # noqa: ANN001
        with self._lock:
            self.keys[str(sample.key_expr)].append(sample.payload.to_bytes())


def test_a_client_without_a_certificate_or_from_another_ca_cannot_connect(router, keydir, tmp_path) -> None:
    import zenoh

    _, ep = router
    with pytest.raises(zenoh.ZError):  # trusts the deployment's CA, but has no certificate to present
        open_raw(ZenohSettings("client", (ep,), tls=Tls(str(keydir / "ca.pem"), None, None)))
    other = tmp_path / "other"
    init_keys(other, FLEET)
    with pytest.raises(zenoh.ZError):  # a certificate of another deployment: the router does not trust it
        _client(ep, other, "uav-1")
    with pytest.raises(zenoh.ZError):  # plain TCP to a TLS listener
        open_raw(ZenohSettings("client", (ep.replace("tls/", "tcp/"),)))
    _client(ep, keydir, "uav-1").close()  # the control: the deployment's own certificate connects


def test_an_agent_publishes_only_under_its_own_vehicle_and_never_reads_the_truth(
    router, keydir: Path
) -> None:
    r, ep = router
    rec = _client(ep, keydir, "recorder")
    uav1 = _client(ep, keydir, "uav-1")
    uav2 = _client(ep, keydir, "uav-2")
    gcs = _client(ep, keydir, "gcs")
    try:
        seen = _Heard(rec, "sar/**")
        u1 = _Heard(uav1, "sar/uav/*/probmap", "sar/sim/clock", "sar/sim/truth/**", "sar/**")
        g = _Heard(gcs, "sar/uav/**")
        time.sleep(1.0)
        uav2.put("sar/uav/2/probmap", b"mine")
        uav2.put("sar/uav/1/probmap", b"forged")  # another vehicle's key
        uav2.put("sar/usv/101/charge_assignment", b"forged")
        uav2.put("sar/sim/truth/targets", b"forged truth")
        gcs.put("sar/uav/1/charge_request", b"gcs may not publish")
        r.put("sar/sim/clock", b"tick")  # the fleet's own streams, from the router's session
        r.put("sar/sim/truth/targets", b"truth")
        r.put("sar/sim/uav/2/camera", b"not uav-1's camera")
        # The controls first (each publisher's legitimate messages, however loaded the machine), then a
        # grace for anything forged that might still be on its way.
        deadline = time.monotonic() + 20.0
        while time.monotonic() < deadline and not (
            "sar/uav/2/probmap" in seen.keys
            and "sar/sim/uav/2/camera" in seen.keys
            and "sar/uav/2/probmap" in g.keys
        ):
            time.sleep(0.05)
        time.sleep(1.0)
        assert seen.keys.get("sar/uav/2/probmap") == [b"mine"]  # the control: a legitimate message arrives
        assert "sar/uav/1/probmap" not in seen.keys and "sar/usv/101/charge_assignment" not in seen.keys
        assert seen.keys.get("sar/sim/truth/targets") == [b"truth"]  # only the fleet's, not the forgery
        assert "sar/uav/1/charge_request" not in seen.keys
        # (what the router delivers to a session reaches each of its matching subscribers, so uav-1's
        # refused "sar/**" sees copies of what its allowed subscriptions brought, and nothing else)
        assert set(u1.keys.get("sar/uav/2/probmap", [])) == {b"mine"}
        assert set(u1.keys.get("sar/sim/clock", [])) == {b"tick"}
        assert not any(k.startswith("sar/sim/truth") for k in u1.keys), dict(u1.keys)
        assert "sar/sim/uav/2/camera" not in u1.keys
        assert g.keys.get("sar/uav/2/probmap") == [b"mine"]
    finally:
        for s in (rec, uav1, uav2, gcs):
            s.close()


def test_a_shore_recorder_joins_the_secured_fleet_with_its_certificate(keydir: Path, tmp_path: Path) -> None:
    """``seasar record --keys`` records a secured run from outside the fleet's process: the simulator's
    streams and the agents' (the recorder's certificate reads everything)."""
    ep = free_loopback_endpoint().replace("tcp/", "tls/")
    fleet = subprocess.Popen([sys.executable, "-m", "seasar", "sitl", "--uavs", "2", "--usvs", "1", "--speedup", "4",
                              "--duration-s", "600", "--base-port", "0", "--agents", "inproc", "--keys", str(keydir),
                              "--zenoh-listen", ep, "--no-log"],
                             stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)  # fmt: skip
    out = tmp_path / "shore.mcap"
    try:
        # Record once the mission is flying (its first progress line), not after a fixed wait: on a loaded
        # machine the agents take longer to start than any wait would allow.
        for line in fleet.stdout:
            if "coverage" in line:
                break
        r = _seasar("record", str(out), "--keys", str(keydir), "--zenoh-connect", ep, "--duration-s", "6")
        assert r.returncode == 0, r.stderr
    finally:
        fleet.terminate()
        fleet.communicate(timeout=20)  # drains what it printed on the way out
    topics = {m.topic for m in LogReader(out).messages()}
    assert {"sar/sim/clock", "sar/uav/1/telemetry", "sar/usv/101/probmap"} <= topics, topics
    assert "sar/sim/uav/1/link" in topics and "sar/sim/uav/1/camera" in topics
    r = _seasar("record", str(tmp_path / "x.mcap"), "--keys", str(keydir), "--duration-s", "1")
    assert r.returncode == 2 and "give --zenoh-connect" in r.stderr
