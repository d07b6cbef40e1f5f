"""Running a logging command again never overwrites the earlier log: it is moved aside to ``NAME.1.mcap``
(real processes, Zenoh over loopback)."""

from __future__ import annotations

from pathlib import Path

from tests.helpers import seasar_process as _seasar


def test_record_twice_keeps_the_first_log(tmp_path: Path):
    first = None
    for i in range(2):
        r = _seasar("record", "out.mcap", "--duration-s", "0.3", "--seed", str(i), cwd=tmp_path, timeout_s=60)
        assert r.returncode == 0, r.stderr
        if i == 0:
            first = (tmp_path / "out.mcap").read_bytes()
            assert r.stderr == ""
        else:
            assert r.stderr.strip() == "seasar: out.mcap exists; moved it to out.1.mcap"
    assert (tmp_path / "out.1.mcap").read_bytes() == first
    assert (tmp_path / "out.mcap").stat().st_size > 0


def test_sitl_twice_with_the_same_log_keeps_both(tmp_path: Path):
    """The README's ``seasar sitl ... --log logs/demo.mcap`` keeps working when run again, and keeps the old run."""
    from seasar.bridges.mcap_io import LogReader

    args = ("sitl", "--lockstep", "--duration-s", "2", "--agents", "none", "--base-port", "0", "--quiet")
    for _ in range(2):
        r = _seasar(*args, "--log", "logs/demo.mcap", cwd=tmp_path)
        assert r.returncode == 0, r.stderr
    assert "logs/demo.mcap exists; moved it to logs/demo.1.mcap" in r.stderr
    for name in ("demo.mcap", "demo.1.mcap"):
        assert LogReader(tmp_path / "logs" / name).report.indexed  # both finished, neither overwritten


def test_record_that_cannot_start_leaves_the_old_log_in_place(tmp_path: Path):
    import socket

    (tmp_path / "out.mcap").write_bytes(b"an earlier run")
    with socket.socket() as busy:  # the port the recorder would listen on is taken: its session fails
        busy.bind(("127.0.0.1", 0))
        busy.listen()
        port = busy.getsockname()[1]
        listen = ["--zenoh-listen", f"tcp/127.0.0.1:{port}"]
        r = _seasar("record", "out.mcap", "--duration-s", "0.3", *listen, cwd=tmp_path, timeout_s=60)
    assert r.returncode == 2 and "Traceback" not in r.stderr
    assert r.stderr.count("\n") == 1 and "cannot open the Zenoh session" in r.stderr
    assert (tmp_path / "out.mcap").read_bytes() == b"an earlier run"
    assert not (tmp_path / "out.1.mcap").exists()


def test_replay_save_twice_keeps_the_first_recording(tmp_path: Path):
    from tests.unit.mini_mission import write_mission

    write_mission(tmp_path / "run.mcap")
    recordings = []
    for _ in range(2):
        r = _seasar("replay", "run.mcap", "--save", "run.rrd", cwd=tmp_path, timeout_s=60)
        assert r.returncode == 0, r.stderr
        recordings.append((tmp_path / "run.rrd").read_bytes())
    assert r.stderr.strip() == "seasar: run.rrd exists; moved it to run.1.rrd"
    assert (tmp_path / "run.1.rrd").read_bytes() == recordings[0]  # the first recording, moved aside whole
    assert recordings[1][:4] == b"RRF2" and len(recordings[1]) > 1000


def test_sitl_whose_log_cannot_be_read_back_says_so(tmp_path: Path, monkeypatch, capsys):
    """A log that vanished while the mission flew: one line, exit 1, and the simulator's account still printed."""
    from seasar.analysis import metrics
    from seasar.bridges.mcap_io import LogError
    from seasar.cli import main

    def gone(path, *args, **kwargs):
        raise LogError(f"cannot read {path}: No such file or directory")

    monkeypatch.setattr(metrics, "metrics_from_log", gone)
    log = tmp_path / "run.mcap"
    argv = [
        "sitl",
        "--lockstep",
        "--duration-s",
        "2",
        "--agents",
        "none",
        "--base-port",
        "0",
        "--log",
        str(log),
    ]
    assert main(argv) == 1
    out, err = capsys.readouterr()
    assert (
        err.strip()
        == f"seasar sitl: cannot read the log back for its summary: cannot read {log}: No such file or directory"
    )
    assert "the simulator's account" in out and "Traceback" not in out + err


def test_a_live_recording_of_a_sar_case_holds_its_poc_and_pos(tmp_path: Path):
    """``seasar sitl --rerun-save`` on a SAR case draws the POC over time and the POS curve as the replay of
    its log does; the paper case's live recording has no SAR layer."""
    from rerun.chunk import RrdReader

    def rows(rrd: Path) -> dict[str, int]:
        out: dict[str, int] = {}
        for chunk in RrdReader(rrd).stream():
            out[chunk.entity_path] = out.get(chunk.entity_path, 0) + len(chunk.to_record_batch())
        return out

    flags = (
        "--uavs",
        "2",
        "--usvs",
        "1",
        "--lockstep",
        "--duration-s",
        "180",
        "--agents",
        "inproc",
        "--base-port",
        "0",
    )
    for scenario in ("drift-piw", "paper"):
        rrd = tmp_path / f"{scenario}.rrd"
        r = _seasar(
            "sitl", "--scenario", scenario, *flags, "--no-log", "--rerun-save", str(rrd), timeout_s=240
        )
        assert r.returncode == 0, r.stderr
        got = rows(rrd)
        if scenario == "drift-piw":
            assert got.get("/derived/sar/poc", 0) >= 3 and got.get("/derived/sar/pos", 0) >= 3, got
        else:
            assert not [e for e in got if e.startswith("/derived/sar/")], got
            assert got.get("/sar/uav/1/telemetry/position", 0) > 0, got
