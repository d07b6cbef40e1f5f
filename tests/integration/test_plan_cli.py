"""``seasar plan`` and ``seasar eval planning`` run as real processes."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from tests.helpers import assert_drawn_png

QUICK = ("--population", "6", "--patience", "4")  # a short SFS run keeps the tests fast


def _seasar(*args: str, cwd: Path | None = None) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "seasar", *args], capture_output=True, text=True, timeout=120, cwd=cwd
    )


def _points_file(tmp_path: Path) -> Path:
    f = tmp_path / "in.json"
    rng = np.random.default_rng(0)
    doc = {"starts": [[0.0, 0.0], [5000.0, 5000.0]], "points": rng.uniform(0, 5000, (15, 2)).tolist()}
    f.write_text(json.dumps(doc))
    return f


def _check(out: dict) -> None:
    assert sorted(i for route in out["routes"] for i in route) == list(range(15))
    assert len(out["routes"]) == 2
    assert out["length_m"] > 0 and out["makespan_s"] > 0 and out["fitness"] > 0


def test_plan_points_json(tmp_path):
    r = _seasar("plan", "--points", str(_points_file(tmp_path)), "--seed", "3", "--json", *QUICK)
    assert r.returncode == 0, r.stderr
    _check(json.loads(r.stdout))


@pytest.mark.parametrize("method", ["sfs", "greedy", "kmeans"])
def test_plan_methods_in_process(tmp_path, capsys, method):
    from seasar.cli import main

    f = str(_points_file(tmp_path))
    assert main(["plan", "--points", f, "--method", method, "--objective", "max", "--json", *QUICK]) == 0
    _check(json.loads(capsys.readouterr().out))
    assert main(["plan", "--points", f, "--method", method, *QUICK]) == 0
    assert "USV 1" in capsys.readouterr().out


def test_plan_from_map(tmp_path):
    prob = np.full((10, 10), 0.1)
    prob[2, 3] = prob[7, 7] = prob[8, 1] = 0.9
    np.save(tmp_path / "map.npy", prob)
    (tmp_path / "starts.json").write_text(json.dumps({"starts": [[0.0, 0.0]]}))
    r = _seasar(
        "plan",
        "--map",
        str(tmp_path / "map.npy"),
        "--threshold",
        "0.5",
        "--starts",
        str(tmp_path / "starts.json"),
        "--json",
    )
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    assert len(out["points"]) == 3 and sorted(out["routes"][0]) == [0, 1, 2]


BAD = [
    ('{"starts": [[0, 0]], "points": [[1, NaN]]}', []),
    ('{"starts": [[0, 0]], "points": []}', []),
    ('{"starts": [[0, 0]], "points": [[1, 2, 3]]}', []),
    ('{"starts": [], "points": [[1, 2]]}', []),
    ('{"starts": [[0, 0]], "points": [[1, 2], [3]]}', []),
    ('{"points": [[1, 2]]}', []),
    ("not json", []),
    ('{"starts": [[0, 0]], "points": [[1, 2]]}', ["--method", "astar"]),
    ('{"starts": [[0, 0]], "points": [[1, 2]]}', ["--objective", "mean"]),
]


@pytest.mark.parametrize("content, extra", BAD[:3])
def test_plan_bad_input_is_one_line_and_exit_2(tmp_path, content, extra):
    f = tmp_path / "bad.json"
    f.write_text(content)
    r = _seasar("plan", "--points", str(f), *extra)
    assert r.returncode == 2
    assert r.stdout == ""
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("seasar: error:"), r.stderr


@pytest.mark.parametrize("content, extra", BAD)
def test_plan_bad_input_in_process(tmp_path, capsys, content, extra):
    from seasar.cli import main

    f = tmp_path / "bad.json"
    f.write_text(content)
    assert main(["plan", "--points", str(f), *extra]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("seasar: error:")


def test_plan_map_without_threshold_is_a_usage_error(tmp_path, capsys):
    from seasar.cli import main

    np.save(tmp_path / "map.npy", np.zeros((3, 3)))
    assert main(["plan", "--map", str(tmp_path / "map.npy")]) == 2
    np.save(tmp_path / "nan.npy", np.full((3, 3), np.nan))
    (tmp_path / "s.json").write_text('{"starts": [[0, 0]]}')
    assert (
        main(
            [
                "plan",
                "--map",
                str(tmp_path / "nan.npy"),
                "--threshold",
                "0.5",
                "--starts",
                str(tmp_path / "s.json"),
            ]
        )
        == 2
    )
    assert main(["plan", "--points", str(_points_file(tmp_path)), "--population", "1"]) == 2
    assert len(capsys.readouterr().err.strip().splitlines()) == 3


def test_eval_planning_writes_both_figures(tmp_path):
    r = _seasar(
        "eval",
        "planning",
        "--points",
        "12",
        "--seeds",
        "1",
        "--usvs",
        "2",
        "--fig5-usvs",
        "2",
        "--out",
        str(tmp_path),
        *QUICK,
    )
    assert r.returncode == 0, r.stderr
    assert_drawn_png(tmp_path / "fig4_planning_lengths.png")
    assert_drawn_png(tmp_path / "fig5_planning_paths.png")
    assert "SFS" in r.stdout
