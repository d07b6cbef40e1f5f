"""RerunSink's pure parts: the probability image (orientation, colour map, unseen cells), sea coordinates and
the blueprint; and the sink on a memory recording (no file, no viewer)."""

from __future__ import annotations

import numpy as np
import pytest

from seasar.analysis import rerun_sink as rs
from tests.unit.mini_mission import mission_messages

pytestmark = pytest.mark.timeout(60)


def test_probability_rgb_north_up_and_unseen() -> None:
    lut = rs.viridis_lut()
    assert lut.shape == (257, 3) and lut.dtype == np.uint8
    n_pos = np.zeros((3, 2), np.int32)
    n_neg = np.zeros((3, 2), np.int32)
    n_pos[0, 0] = 2  # south-west cell: P = 81/82
    n_neg[2, 1] = 2  # north-east cell: P = 1/82
    img = rs.probability_rgb(n_pos, n_neg, 0.9, 0.1, lut)
    assert img.shape == (3, 2, 3) and img.dtype == np.uint8 and img.flags["C_CONTIGUOUS"]
    assert tuple(img[2, 0]) == tuple(lut[int(81 / 82 * 255)])  # grid row 0 (south) is the image's last row
    assert tuple(img[0, 1]) == tuple(lut[int(1 / 82 * 255)])  # grid row 2 (north) is the first
    assert tuple(img[1, 0]) == rs._UNSEEN_RGB  # never looked at
    assert rs.sea_xy(250.0, 350.0) == (350.0, -250.0)


def test_blueprint_builds() -> None:
    import rerun.blueprint as rrb

    assert isinstance(rs.make_blueprint([1, 2], [101]), rrb.Blueprint)
    assert isinstance(rs.make_blueprint([], []), rrb.Blueprint)


def test_sink_counts_and_skips(tmp_path) -> None:
    import rerun as rr

    rec = rr.RecordingStream("seasar-test")
    rec.save(str(tmp_path / "x.rrd"))
    sink = rs.RerunSink(rec, flush_every_s=5.0, blueprint=rs.make_blueprint([1, 2], [101]))
    msgs = mission_messages()
    for key, msg in msgs:
        sink.on_message(key, msg, msg.stamp_ns)
    sink.on_message("not/a/key", None, 0)
    sink.close()
    rec.flush()
    rec.disconnect()
    drawn = [k for k, _ in msgs if rs.is_drawn(k)]
    assert sink.stats.messages == len(msgs)  # every name-tree message is taken
    assert sink.stats.ignored == len(msgs) - len(drawn) + 1
    # 4 UAV maps + 1 USV map + fused maps at 45 s, 100 s (the 50 s one is within 20 s of 45 s, superseded)
    # and 110 s (pending, drawn at close)
    assert sink.stats.images == 4 + 1 + 3
