"""``seasar eval endurance`` flown: drift-piw with 2 UAVs and 1 USV, 300 s, 2 seeds, 2 stacks; its table's
rows, and a second call that reuses the logs and gives the same figures as JSON."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from tests.helpers import seasar_process

pytestmark = pytest.mark.timeout(400)

A, B = "greedy_ig/greedy/assign", "greedy_ig/follow/follow"


def test_eval_endurance_table_then_reused_logs(tmp_path: Path) -> None:
    args = [
        "eval",
        "endurance",
        "--scenario",
        "drift-piw",
        "--uavs",
        "2",
        "--usvs",
        "1",
        "--duration-s",
        "300",
    ]
    args += ["--seeds", "1-2", "--stacks", f"{A},{B}", "--out-dir", str(tmp_path)]
    r = seasar_process(*args, timeout_s=360)
    assert r.returncode == 0, r.stderr
    lines = r.stdout.splitlines()
    assert sum("flown in" in line for line in lines) == 4
    logs = sorted(p.name for p in (tmp_path / "usv").glob("*.mcap"))
    assert logs == sorted(f"{s.replace('/', '-')}-s{k}.mcap" for s in (A, B) for k in (1, 2))
    head = next(i for i, line in enumerate(lines) if line.startswith("stack"))
    # 300 s: no POS at 1 h; the run's end, then the rest of the columns
    assert "POS end" in lines[head] and "POS 1h" not in lines[head] and "below E_th" in lines[head]
    assert lines[head + 1].split()[0] == A and lines[head + 2].split()[0] == B
    assert any(line.strip().startswith(f"{B} - {A}") for line in lines)
    assert "gap to the bound" not in r.stdout  # one world: no bound in the run
    # both rows: survivors found within their survival time, out of the case's 4
    for row in (lines[head + 1], lines[head + 2]):
        cells = row.split()
        assert cells[3].endswith("/4") and float(cells[3].split("/")[0]) <= 4

    again = seasar_process(*args, "--json", timeout_s=120)
    assert again.returncode == 0, again.stderr
    assert again.stderr.count("log reused") == 4 and "flown in" not in again.stderr
    doc = json.loads(again.stdout)
    assert doc["seeds"] == [1, 2] and doc["duration_s"] == 300
    usv = doc["worlds"]["usv"]
    assert list(usv["stacks"]) == [A, B] and list(usv["paired"]) == [f"{B} - {A}"]
    for s in usv["stacks"].values():
        assert 0.0 < s["pos_end"] <= 1.0 and "pos_1h" not in s
        hours = s["searching_h"] + s["transit_h"] + s["charging_h"] + s["waiting_h"]
        assert 0.05 < hours <= 2 * 300 / 3600 + 1e-9 and s["searching_h"] > 0
        assert s["lowest_wh"] > doc["e_th_wh"] and s["below_eth_s"] == 0.0
    mean, lo, hi = usv["paired"][f"{B} - {A}"]["pos_end"]
    assert lo <= mean <= hi

    # a kept log flown with another fleet is not reused as if it were this one's
    other = [a if a != "2" else "3" for a in args]  # --uavs 3 (the seeds' "1-2" is one word)
    bad = seasar_process(*other, timeout_s=120)
    assert bad.returncode == 2 and "Traceback" not in bad.stderr
    assert (
        "was flown with other settings" in bad.stderr
        and "remove it or choose another --out-dir" in bad.stderr
    )
    assert len(bad.stderr.strip().splitlines()) == 1
