"""Running a logging command again never overwrites the earlier log: it is moved aside to ``NAME.1.mcap``
(real processes, Zenoh over loopback)."""

from __future__ import annotations

from pathlib import Path

from tests.unit.test_cli_bad_input import _seasar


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
    from bridges.mcap_io import LogReader

    args = ("sitl", "--lockstep", "--duration-s", "2", "--agents", "none", "--base-port", "0", "--quiet")
    for _ in range(2):
        r = _seasar(*args, "--log", "logs/demo.mcap", cwd=tmp_path)
        assert r.returncode == 0, r.stderr
    assert "logs/demo.mcap exists; moved it to logs/demo.1.mcap" in r.stderr
    for name in ("demo.mcap", "demo.1.mcap"):
        assert LogReader(tmp_path / "logs" / name).report.indexed  # both finished, neither overwritten
