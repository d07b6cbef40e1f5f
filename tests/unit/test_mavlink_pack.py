"""The fast MAVLink packer gives the very bytes pymavlink's packer gives, and the frames parse back."""

from __future__ import annotations

import random

from bridges.mavlink import mav, pack


def _frames(m: mav.MAVLink) -> list:
    r = random.Random(3)
    return [
        m.heartbeat_encode(2, 3, 217, r.randint(0, 20), 4),
        m.global_position_int_encode(r.randint(0, 2**31), 359_000_000, 1_207_000_000, 150_000, 0, -5, 3, 0, 35999),
        m.local_position_ned_encode(r.randint(0, 2**31), 1234.5, -20.25, -150.0, 11.0, 0.0, 0.0),
        m.attitude_encode(100, 0.1, -0.2, 3.1, 0.0, 0.0, 0.0),
        m.sys_status_encode(1, 1, 1, 100, 22000, 100, 50, 0, 7, 0, 0, 0, 0),
        m.extended_sys_state_encode(0, 2),
        m.system_time_encode(0, 123456),
        m.vfr_hud_encode(11.1, 11.1, 90, 50, 150.0, 0.0),
        m.gps_raw_int_encode(10**9, 3, 359_000_000, 1_207_000_000, 150_000, 80, 120, 1111, 9000, 14),
        m.mission_current_encode(3, 6),
        m.command_ack_encode(400, 0),
        m.battery_status_encode(0, 0, 1, 32767, [22000] + [65535] * 9, 500, 120, 4321, 55, 0, 7),  # arrays
        m.statustext_encode(6, b"Takeoff complete"),  # chars
        m.param_value_encode(b"FS_GCS_TIMEOUT", 15.0, 9, 14, 3),
    ]


def test_fast_pack_matches_pymavlink_and_parses_back():
    m = mav.MAVLink(None, srcSystem=7, srcComponent=1)
    rx = mav.MAVLink(None, srcSystem=255, srcComponent=0)
    for seq in (0, 1, 200, 255):
        m.seq = seq
        for msg in _frames(m):
            fast = pack(msg, m)
            assert fast == msg.pack(m), msg.get_type()
            back = rx.parse_buffer(fast)
            assert back and back[0].get_type() == msg.get_type()
            assert back[0].get_seq() == seq and back[0].get_srcSystem() == 7


def test_trailing_zero_payload_bytes_are_trimmed_like_mavlink2():
    m = mav.MAVLink(None, srcSystem=1, srcComponent=1)
    zero = m.local_position_ned_encode(0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    assert len(pack(zero, m)) == len(zero.pack(m)) == 12 + 1  # header 10 + 1 byte payload + CRC 2
