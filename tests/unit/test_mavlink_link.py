"""The UDP link under hostile traffic: who becomes a vehicle's peer, and a client that is not heard at first."""

from __future__ import annotations

import random
import socket
import time

import pytest

from seasar.bridges.mavlink import MAX_PEERS, MavlinkUdp, mav, parse_connection
from seasar.bridges.mavlink_client import ANNOUNCE_PERIOD_S, VehicleClient


def drain(link: MavlinkUdp, wait_s: float = 0.05) -> list:
    time.sleep(wait_s)
    return link.recv_all()


@pytest.fixture
def vehicle():
    v = MavlinkUdp(1, bind=("127.0.0.1", 0))
    yield v
    v.close()


def udp() -> socket.socket:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    return s


def heartbeat_bytes(sysid: int = 255) -> bytes:
    m = mav.MAVLink(None, srcSystem=sysid, srcComponent=190)
    return m.heartbeat_encode(mav.MAV_TYPE_GCS, mav.MAV_AUTOPILOT_INVALID, 0, 0, 0).pack(m)


def test_a_sender_of_garbage_never_becomes_a_peer(vehicle: MavlinkUdp) -> None:
    junk = udp()
    hb = bytearray(heartbeat_bytes())
    hb[-1] ^= 0xFF  # bad CRC
    unknown_id = bytes([0xFD, 2, 0, 0, 1, 200, 190, 0xFF, 0xFF, 0xFF, 1, 2, 0, 0])  # no CRC extra to check
    # Seeded junk: unseeded random bytes now and then hold a frame of an unknown id by chance (such a
    # frame has no CRC extra to check), which made the count below flaky.
    rng = random.Random(7)
    for data in (rng.randbytes(200), b"\xfd" + rng.randbytes(30), bytes(hb), unknown_id, b""):
        junk.sendto(data, ("127.0.0.1", vehicle.port))
    drain(vehicle)
    assert vehicle.peers == {}
    assert vehicle.stats.rx_datagrams == 5
    assert vehicle.stats.rx_msgs == 1  # the unknown id decodes (as UNKNOWN_*) and still makes no peer
    vehicle.send(
        vehicle.mav.heartbeat_encode(mav.MAV_TYPE_QUADROTOR, mav.MAV_AUTOPILOT_ARDUPILOTMEGA, 0, 0, 0)
    )
    assert vehicle.stats.tx_msgs == 0  # nobody to answer
    junk.sendto(heartbeat_bytes(), ("127.0.0.1", vehicle.port))  # the same sender, now with a real message
    assert [m.get_type() for m, _ in drain(vehicle)] == ["HEARTBEAT"]
    assert list(vehicle.peers) == [junk.getsockname()]
    junk.close()


def test_a_flood_of_junk_senders_does_not_evict_a_client(vehicle: MavlinkUdp) -> None:
    client = udp()
    client.sendto(heartbeat_bytes(), ("127.0.0.1", vehicle.port))
    drain(vehicle)
    socks = [udp() for _ in range(2 * MAX_PEERS)]
    rng = random.Random(11)
    for s in socks:
        s.sendto(rng.randbytes(64), ("127.0.0.1", vehicle.port))
    drain(vehicle)
    assert list(vehicle.peers) == [client.getsockname()]
    assert vehicle.stats.peers_dropped == 0
    for s in [client, *socks]:
        s.close()


def test_a_client_announces_itself_until_the_vehicle_answers() -> None:
    fake = udp()  # a vehicle that drops the first heartbeats, then answers
    fake.settimeout(2.0)
    port = fake.getsockname()[1]
    with VehicleClient(f"udpout:127.0.0.1:{port}") as c:
        c.send_heartbeat()
        fake.recvfrom(4096)  # lost: the vehicle never sees it
        t0 = time.monotonic()
        while time.monotonic() - t0 < 2.5 * ANNOUNCE_PERIOD_S:
            c.poll(0.02)
        got = 0
        fake.settimeout(0.05)
        try:
            while True:
                _, client_addr = fake.recvfrom(4096)
                got += 1
        except TimeoutError:
            pass
        assert got >= 2  # re-announced on a wall-clock cadence while unheard
        m = mav.MAVLink(None, srcSystem=1, srcComponent=1)
        hb = m.heartbeat_encode(mav.MAV_TYPE_QUADROTOR, mav.MAV_AUTOPILOT_ARDUPILOTMEGA, 0, 0, 0).pack(m)
        fake.sendto(hb, client_addr)
        c.wait(lambda m: True, timeout_s=2.0, types=("HEARTBEAT",))
        assert c.target_system == 1
        try:  # an announcement sent before the heartbeat arrived may still be on its way
            while True:
                fake.recvfrom(4096)
        except TimeoutError:
            pass
        t0 = time.monotonic()
        while time.monotonic() - t0 < 2.5 * ANNOUNCE_PERIOD_S:
            c.poll(0.02)
        with pytest.raises(TimeoutError):
            fake.recvfrom(4096)  # heard: no more wall-clock announcements (heartbeats follow vehicle time)
    fake.close()


def test_connection_strings() -> None:
    assert parse_connection("udpout:127.0.0.1:14600") == ("127.0.0.1", 14600)
    assert parse_connection("127.0.0.1:1") == ("127.0.0.1", 1)
    for bad in ("udpout:127.0.0.1:99999", "udpout:127.0.0.1:0", "udpout:127.0.0.1", "tcp:1.2.3.4:x"):
        with pytest.raises(ValueError, match="not a UDP MAVLink address"):
            parse_connection(bad)
