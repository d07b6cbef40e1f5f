"""RerunSink's pure parts: the probability image (orientation, colour map, unseen cells), sea coordinates and
the blueprint; and the sink on a memory recording (no file, no viewer)."""

from __future__ import annotations

import numpy as np
import pytest

from seasar.analysis import rerun_sink as rs
from seasar.analysis import rerun_view as rv
from tests.unit.mini_mission import mission_messages

pytestmark = pytest.mark.timeout(60)


def test_probability_rgb_north_up_and_unseen() -> None:
    lut = rv.viridis_lut()
    assert lut.shape == (257, 3) and lut.dtype == np.uint8
    n_pos = np.zeros((3, 2), np.int32)
    n_neg = np.zeros((3, 2), np.int32)
    n_pos[0, 0] = 2  # south-west cell: P = 81/82
    n_neg[2, 1] = 2  # north-east cell: P = 1/82
    img = rv.probability_rgb(n_pos, n_neg, 0.9, 0.1, lut)
    assert img.shape == (3, 2, 3) and img.dtype == np.uint8 and img.flags["C_CONTIGUOUS"]
    assert tuple(img[2, 0]) == tuple(lut[int(81 / 82 * 255)])  # grid row 0 (south) is the image's last row
    assert tuple(img[0, 1]) == tuple(lut[int(1 / 82 * 255)])  # grid row 2 (north) is the first
    assert tuple(img[1, 0]) == rv.UNSEEN_RGB  # never looked at
    assert rv.sea_xy(250.0, 350.0) == (350.0, -250.0)


def test_blueprint_builds() -> None:
    import rerun.blueprint as rrb

    assert isinstance(rv.make_blueprint([1, 2], [101]), rrb.Blueprint)
    assert isinstance(rv.make_blueprint([], []), rrb.Blueprint)


def test_sink_counts_and_skips(tmp_path) -> None:
    import rerun as rr

    rec = rr.RecordingStream("seasar-test")
    rec.save(str(tmp_path / "x.rrd"))
    sink = rs.RerunSink(rec, flush_every_s=5.0, blueprint=rv.make_blueprint([1, 2], [101]))
    msgs = mission_messages()
    for key, msg in msgs:
        sink.on_message(key, msg, msg.stamp_ns)
    sink.on_message("not/a/key", None, 0)
    sink.close()
    rec.flush()
    rec.disconnect()
    assert sink.stats.messages == len(msgs)  # every name-tree message is taken
    # Not drawn, counted by hand from tests/unit/mini_mission.py: the clock at 0..120 s (121), UAV 2's Sync
    # every second (121), UAV 1's camera frames every 10 s from 0 to 110 s (12), and the key that does not
    # parse (1).
    assert sink.stats.ignored == 121 + 121 + 12 + 1
    # 4 UAV maps + 1 USV map + fused maps at 45 s, 100 s (the 50 s one is within 20 s of 45 s, superseded)
    # and 110 s (pending, drawn at close)
    assert sink.stats.images == 4 + 1 + 3


@pytest.mark.parametrize(
    ("key", "drawn"),
    [
        ("sar/sim/clock", False),
        ("sar/uav/2/sync", False),
        ("sar/sim/uav/1/camera", False),
        ("sar/sim/usv/101/sensor", False),
        ("sar/uav/1/probmap", True),
        ("sar/usv/101/telemetry", True),
        ("sar/sim/truth/targets", True),
        ("sar/uav/1/charge_request", True),
        ("sar/uav/1/looks", False),
        ("sar/sim/truth/detections", True),
        ("not/a/key", False),
    ],
)
def test_what_live_view_decodes(key: str, drawn: bool) -> None:
    """Live view decodes only what the sink draws: camera, sensor, clock and sync frames are skipped."""
    assert rv.is_drawn(key) is drawn


def test_link_counts_become_one_series_per_reason(tmp_path) -> None:
    """A secured run's link counts (``sar/sim/<kind>/<id>/link``) are drawn as a scalar series per reason, so
    an attack shows as a step in the replay."""
    import rerun as rr

    from seasar.bridges.zenoh.codecs import LinkStatus

    rec = rr.RecordingStream("seasar-test")
    rec.save(str(tmp_path / "x.rrd"))
    sink = rs.RerunSink(rec, flush_every_s=1000.0)
    key = "sar/sim/uav/1/link"
    for t, unsigned in ((10, 0), (20, 3), (30, 3)):
        sink.on_message(key, LinkStatus(t * 10**9, "uav/1", 100 * t, unsigned, 1, 0, 0), t * 10**9)
    series = sink._scalars
    assert series[f"{key}/unsigned"].values == [0.0, 3.0, 3.0]
    assert series[f"{key}/bad_signature"].t_ns == [10**10, 2 * 10**10, 3 * 10**10]
    assert rv.is_drawn(key)
    sink.close()
    rec.flush()
    rec.disconnect()


def test_the_replay_marks_where_and_when_each_fault_struck(tmp_path) -> None:
    import rerun as rr

    from seasar.bridges.zenoh import codecs, keys

    rec = rr.RecordingStream("seasar-test")
    rec.save(str(tmp_path / "faults.rrd"))
    logged: list[tuple[str, object]] = []

    class Spy:  # the recording, noting what the sink logs where
        def log(self, path: str, what: object, **kw: object) -> None:
            logged.append((path, what))
            rec.log(path, what, **kw)

        def __getattr__(self, name: str) -> object:
            return getattr(rec, name)

    sink = rs.RerunSink(Spy(), flush_every_s=5.0)
    key = keys.faults()
    for msg in (
        codecs.Fault(10_000_000_000, "all", "link", "link:all:loss=0.2", True, 0.2, 0.0, 0.0, "radio"),
        codecs.Fault(
            3_600_000_000_000, "uav/2", "motor", "uav2:motor@3600", True, 0.0, 1200.0, 800.0, "ditch"
        ),
        codecs.Fault(
            3_700_000_000_000, "uav/2", "motor", "uav2:motor@3600", False, 0.0, 1210.0, 805.0, "over"
        ),
    ):
        sink.on_message(key, msg, msg.stamp_ns)
    sink.close()
    rec.flush()
    rec.disconnect()
    lines = [w for p, w in logged if p == f"{key}/log"]
    assert len(lines) == 3  # each strike and end, in the fault log
    marks = [w for p, w in logged if p == key]
    assert len(marks) == 1  # one place on the map: the UAV's (a link impairment of every vehicle has none)
    pts = marks[0].positions.as_arrow_array().to_pylist()
    assert pts == [list(rv.sea_xy(1200.0, 800.0))]
    assert "uav2:motor@3600 at 3600 s" in marks[0].labels.as_arrow_array().to_pylist()[0]
