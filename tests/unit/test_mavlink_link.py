"""The links under hostile traffic: who becomes a vehicle's peer, a client that is not heard at first; the
link URLs, and the TCP and serial links (frames across reads, junk, signing, a dropped connection)."""

from __future__ import annotations

import random
import socket
import time

import pytest

from seasar.bridges.mavlink import (
    MAX_PEERS,
    LinkUrl,
    MavlinkStream,
    MavlinkUdp,
    Signing,
    mav,
    open_link,
    parse_connection,
    parse_link,
)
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
    with pytest.raises(ValueError, match="not a UDP MAVLink link: 'tcp:1.2.3.4:5760'"):
        parse_connection("tcp:1.2.3.4:5760")  # a link, but not one a UDP socket serves


@pytest.mark.parametrize(
    "text, url",
    [
        ("udp:0.0.0.0:14550", LinkUrl("udp", "0.0.0.0", 14550)),
        ("udpin:127.0.0.1:14550", LinkUrl("udp", "127.0.0.1", 14550)),
        ("udpout:127.0.0.1:14600", LinkUrl("udpout", "127.0.0.1", 14600)),
        ("127.0.0.1:14600", LinkUrl("udpout", "127.0.0.1", 14600)),
        ("tcp:127.0.0.1:5760", LinkUrl("tcp", "127.0.0.1", 5760)),
        ("tcpin:0.0.0.0:5762", LinkUrl("tcpin", "0.0.0.0", 5762)),
        ("tcp:localhost:65535", LinkUrl("tcp", "localhost", 65535)),
        ("/dev/ttyUSB0", LinkUrl("serial", "/dev/ttyUSB0", 115200)),
        ("/dev/ttyUSB0:57600", LinkUrl("serial", "/dev/ttyUSB0", 57600)),
        ("serial:/dev/ttyACM0:921600", LinkUrl("serial", "/dev/ttyACM0", 921600)),
        (
            "serial:/dev/serial/by-id/usb-ArduPilot_fmuv3",
            LinkUrl("serial", "/dev/serial/by-id/usb-ArduPilot_fmuv3", 115200),
        ),
    ],
)
def test_link_urls(text: str, url: LinkUrl) -> None:
    assert parse_link(text) == url


@pytest.mark.parametrize(
    "text, why",
    [
        ("tcp:127.0.0.1:99999", "the port must lie in 1-65535"),
        ("udpout:127.0.0.1:0", "the port must lie in 1-65535"),
        ("tcp:127.0.0.1", "no HOST:PORT"),
        ("tcp::5760", "no HOST:PORT"),
        ("nohost", "no HOST:PORT"),
        ("tcp:1.2.3.4:x", "no HOST:PORT"),
        ("serial:ttyUSB0", "a serial device is a path"),
        ("/dev/ttyUSB0:fast", "the baud rate 'fast' is not a number"),
        ("/dev/ttyUSB0:0", "the baud rate must lie in 50-10000000"),
    ],
)
def test_a_bad_link_url_is_one_line_naming_the_forms(text: str, why: str) -> None:
    with pytest.raises(ValueError) as e:
        parse_link(text)
    line = str(e.value)
    assert "\n" not in line and line.startswith(f"not a MAVLink link: {text!r} ({why}")
    for form in (
        "udp:HOST:PORT",
        "udpout:HOST:PORT",
        "tcp:HOST:PORT",
        "tcpin:HOST:PORT",
        "/dev/DEVICE[:BAUD]",
    ):
        assert form in line


def _hb(link) -> None:  # noqa: ANN001
    link.send(link.mav.heartbeat_encode(mav.MAV_TYPE_QUADROTOR, mav.MAV_AUTOPILOT_ARDUPILOTMEGA, 0, 0, 0))


def _until(link, n: int, timeout_s: float = 3.0) -> list:  # noqa: ANN001
    """What ``link`` receives until ``n`` messages are in (or the time is up)."""
    import select

    got, end = [], time.monotonic() + timeout_s
    while len(got) < n and time.monotonic() < end:
        select.select([link.sock], [], [], 0.02)
        got += link.recv_all()
    return got


def test_tcp_frames_split_across_reads_and_junk_between_them_are_read_whole() -> None:
    server = MavlinkStream(1, 1, LinkUrl("tcpin", "127.0.0.1", 0), serve=True, say=None)
    raw = socket.create_connection(("127.0.0.1", server.port))
    try:
        hb = heartbeat_bytes()
        bad = bytearray(hb)
        bad[-1] ^= 0xFF  # a bad CRC: not a frame, skipped
        stream = b"\x00junk" + hb[:5]
        raw.sendall(stream)
        assert _until(server, 1, 0.3) == []  # half a frame: held
        raw.sendall(hb[5:] + bytes(bad) + b"\xfd\x01" + hb)
        got = _until(server, 2)
        assert [m.get_type() for m, _ in got] == ["HEARTBEAT", "HEARTBEAT"]
        assert server.stats.rx_bad >= 2 and server.stats.rx_msgs == 2
        assert list(server.peers) == [raw.getsockname()]
        _hb(server)  # a peer now: it hears the vehicle
        raw.settimeout(2.0)
        assert raw.recv(4096)[:1] == b"\xfd"
    finally:
        raw.close()
        server.close()


def test_a_tcp_client_reconnects_after_a_drop_and_says_so_once() -> None:
    said: list[str] = []
    server = MavlinkStream(1, 1, LinkUrl("tcpin", "127.0.0.1", 0), serve=True, say=None)
    client = MavlinkStream(255, 190, LinkUrl("tcp", "127.0.0.1", server.port), say=said.append)
    try:
        _hb(client)  # may go before the connect completes: then it is counted lost
        while not _until(server, 1, 0.5):
            _hb(client)
        assert client.connected == 1 and server.connected == 1
        _hb(server)
        assert [m.get_type() for m, _ in _until(client, 1)] == ["HEARTBEAT"]  # the vehicle heard
        for c in list(server._conns.values()):  # the vehicle end drops the connection
            c.sock.shutdown(socket.SHUT_RDWR)
        server.recv_all()
        _until(client, 1, 0.5)  # sees the close, dials again
        for _ in range(100):
            _hb(client)
            if _until(server, 1, 0.05):
                break
        assert client.drops == 1 and client.connects == 2
        assert len(said) == 1 and "was lost" in said[0] and said[0].endswith("drop 1, reconnecting")
        assert client.connected == 1
        _hb(server)
        assert [m.get_type() for m, _ in _until(client, 1)] == ["HEARTBEAT"]
        assert said[1:] == [f"MAVLink tcp:127.0.0.1:{server.port}: connected again"]  # once heard again
    finally:
        client.close()
        server.close()


def test_a_tcp_client_waits_for_a_vehicle_not_there_yet_saying_it_once() -> None:
    probe = socket.socket()
    probe.bind(("127.0.0.1", 0))
    port = probe.getsockname()[1]
    probe.close()  # a port nobody listens on (yet)
    said: list[str] = []
    client = MavlinkStream(255, 190, LinkUrl("tcp", "127.0.0.1", port), say=said.append)
    try:
        end = time.monotonic() + 1.2
        while time.monotonic() < end:
            client.recv_all()
            time.sleep(0.02)
        assert len(said) == 1 and "cannot connect" in said[0]
        server = MavlinkStream(1, 1, LinkUrl("tcpin", "127.0.0.1", port), serve=True, say=None)
        try:
            for _ in range(200):
                _hb(client)
                if _until(server, 1, 0.02):
                    break
            assert client.connected == 1 and len(said) == 1  # connected; not heard yet
            _hb(server)
            _until(client, 1)
            assert said[1:] == [f"MAVLink tcp:127.0.0.1:{port}: connected again"]
        finally:
            server.close()
    finally:
        client.close()


def test_signing_works_the_same_over_tcp() -> None:
    key = bytes(range(32))
    server = MavlinkStream(1, 1, LinkUrl("tcpin", "127.0.0.1", 0), serve=True, say=None)
    server.signing = Signing(key)
    good = MavlinkStream(255, 190, LinkUrl("tcp", "127.0.0.1", server.port), say=None)
    good.signing = Signing(key)
    wrong = MavlinkStream(255, 190, LinkUrl("tcp", "127.0.0.1", server.port), say=None)
    wrong.signing = Signing(bytes(32))
    plain = open_link(f"tcp:127.0.0.1:{server.port}", 255, 190)
    plain.say = None
    try:
        got: list = []
        for _ in range(100):
            for c in (good, wrong, plain):
                _hb(c)
            got += _until(server, 1, 0.02)
            if got and server.stats.rx_bad_signature and server.stats.rx_unsigned:
                break
        assert {a for _, a in got} == {good._conns[good.url.address].sock.getsockname()}
        assert server.stats.rx_bad_signature >= 1 and server.stats.rx_unsigned >= 1
        assert got[0][0].get_msgbuf()[2] & 0x01  # it arrived signed
        _hb(server)  # the vehicle answers its only peer, signed: the good client takes it
        assert [m.get_type() for m, _ in _until(good, 1)] == ["HEARTBEAT"]
    finally:
        for c in (good, wrong, plain, server):
            c.close()


def test_a_serial_link_reads_and_writes_a_pty() -> None:
    import os

    pytest.importorskip("serial")
    master, slave = os.openpty()
    link = open_link(f"{os.ttyname(slave)}:57600", 255, 190)
    try:
        assert isinstance(link, MavlinkStream) and link.url == LinkUrl("serial", os.ttyname(slave), 57600)
        hb = heartbeat_bytes(sysid=7)
        os.write(master, hb[:7])
        os.write(master, hb[7:])
        got = _until(link, 1)
        assert [(m.get_type(), m.get_srcSystem()) for m, _ in got] == [("HEARTBEAT", 7)]
        _hb(link)
        data = os.read(master, 4096)
        assert data[0] == 0xFD and data[5] == 255  # a MAVLink 2 frame from system 255
    finally:
        link.close()
        os.close(master)
        os.close(slave)


def test_a_tcpin_agent_waits_for_the_next_connection_after_a_drop() -> None:
    said: list[str] = []
    agent = open_link(LinkUrl("tcpin", "127.0.0.1", 0), 1, mav.MAV_COMP_ID_ONBOARD_COMPUTER)  # a free port
    agent.say = said.append
    try:
        for attempt in range(2):  # the vehicle (a radio bridge, say) connects out, drops, connects again
            vehicle = MavlinkStream(1, 1, LinkUrl("tcp", "127.0.0.1", agent.port), say=None)
            for _ in range(100):
                _hb(vehicle)
                if _until(agent, 1, 0.02):
                    break
            _hb(agent)  # to every connection: the vehicle hears its agent
            assert [m.get_type() for m, _ in _until(vehicle, 1)] == ["HEARTBEAT"]
            vehicle.close()
            end = time.monotonic() + 2.0
            while agent.connected and time.monotonic() < end:
                _until(agent, 1, 0.02)
            assert agent.drops == attempt + 1
        lost = [s for s in said if "was lost" in s]
        assert len(lost) == 2 and all(s.endswith("waiting for the next connection") for s in lost)
        assert said[1] == f"MAVLink tcpin:127.0.0.1:{agent.port}: connected again"
    finally:
        agent.close()
