"""CleanRL-style smoke test: ``seasar train scs`` in a subprocess on a tiny config; the return rises.

Also: the shipped policies load and serve a scripted request through the Scheduler interface.
"""

from __future__ import annotations

import csv
import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

from tests.helpers import assert_drawn_png

TINY = """
algo = "maddpg"
seed = 3
total_steps = 100
learning_starts = 20
demo_steps = 0
bc_steps = 0
critic_warmup_updates = 10
updates_per_step = 1
eval_every = 20
eval_seeds = [5]
eval_envs = 2
buffer_size = 5000

[env]
n_envs = 4
n_uavs = 3
n_uavs_max = 0  # 3 UAVs in every world (the trainer's default mixes 4-8)
n_usvs = 2
episode_steps = 20

[learner]
hidden = [32, 32]
batch_size = 64
actor_lr = 1e-3  # a 100-slot budget needs the faster rate (the trainer's default is 1e-4)
"""


def test_train_scs_smoke_return_rises(tmp_path: Path):
    cfg = tmp_path / "tiny.toml"
    cfg.write_text(TINY)
    out = tmp_path / "run"
    env = dict(os.environ, OMP_NUM_THREADS="1")

    def train(*extra: str) -> subprocess.CompletedProcess:
        cmd = [sys.executable, "-m", "seasar", "train", "scs", "--config", str(cfg), "--out", str(out)]
        return subprocess.run(
            [*cmd, "--no-progress", *extra], capture_output=True, text=True, timeout=120, env=env
        )

    proc = train()  # how fast it trains is a question for a bench, not for a test
    assert proc.returncode == 0, proc.stderr[-2000:]
    rows = list(csv.DictReader((out / "log.csv").open()))
    assert [int(r["step"]) for r in rows] == [20, 40, 60, 80, 100]
    # the demonstrator-agreement probe's columns are written at every evaluation (what they measure is tested
    # in tests/unit/test_scs_demonstrator.py; this config clones nothing, so no value is expected here)
    probe = ("demo_cos_assigned", "demo_cos_idle_moving", "norm_assigned", "norm_idle_moving", "norm_holding")
    assert all(r[k] != "" and np.isfinite(float(r[k])) for r in rows for k in probe)
    first, last = float(rows[0]["train_return"]), float(rows[-1]["train_return"])
    assert last > first  # the first episode is random play; the last is the learned actor (with noise)
    assert (
        (out / "checkpoint.pt").exists() and (out / "policy.pt").exists() and (out / "policy.json").exists()
    )
    import json

    source = json.loads((out / "policy.json").read_text())["source"]  # provenance: the commit trained from
    assert source["commit"] is None or (len(source["commit"]) == 40 and isinstance(source["dirty"], bool))
    # resumable: a second call continues from the checkpoint and appends to the log
    proc = train("--resume", "--steps", "120")
    assert proc.returncode == 0, proc.stderr[-2000:]
    rows = list(csv.DictReader((out / "log.csv").open()))
    assert int(rows[-1]["step"]) == 120 and len(rows) == 6
    # a log from an older version (other columns) is kept under a free name and a new one started
    log = out / "log.csv"
    lines = log.read_text().splitlines()
    log.write_text("\n".join([lines[0].rsplit(",", 1)[0], *lines[1:]]) + "\n")
    proc = train("--resume", "--steps", "140")
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert (out / "log.old1.csv").read_text().splitlines()[1:] == lines[1:]  # nothing written is lost
    assert [int(r["step"]) for r in csv.DictReader(log.open())] == [140]
    # resuming under another learner is refused in one line naming the key, before anything is written
    cfg.write_text(TINY.replace("hidden = [32, 32]", "hidden = [16, 16]"))
    proc = train("--resume", "--steps", "160")
    assert proc.returncode == 2 and proc.stderr.count("\n") == 1 and "learner.hidden" in proc.stderr, (
        proc.stderr
    )
    assert [int(r["step"]) for r in csv.DictReader(log.open())] == [140]
    # resuming a run that is already as far as asked is one line saying so, not a silent no-op
    cfg.write_text(TINY)
    proc = train("--resume", "--steps", "140")
    assert proc.returncode == 2 and proc.stderr.count("\n") == 1 and "already at step 140" in proc.stderr, (
        proc.stderr
    )


def test_bad_config_is_one_line_usage_error(tmp_path: Path):
    cfg = tmp_path / "bad.toml"
    cfg.write_text("total_step = 5\n")
    proc = subprocess.run(
        [sys.executable, "-m", "seasar", "train", "scs", "--config", str(cfg)],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert proc.returncode == 2 and "total_step: unknown key" in proc.stderr and proc.stderr.count("\n") == 1


@pytest.mark.parametrize("name", ["scs", "iddpg"])
def test_shipped_policy_serves_a_scripted_request(name):
    from seasar.autonomy.charging import FleetConstants, OpenRequest, USVStatus, make_scheduler
    from seasar.autonomy.charging.scs import policy_path

    if not policy_path(name).exists():
        pytest.skip(f"{name}.pt not shipped")
    c = FleetConstants.from_params()
    s = make_scheduler(name)
    req = OpenRequest(4, (3000.0, 3000.0), 40.0, float(c.urgency(np.asarray(40.0))), 0.0)
    usvs = [USVStatus(0, (2000.0, 2000.0)), USVStatus(1, (9000.0, 9000.0)), USVStatus(2, (500.0, 9500.0))]
    with torch.no_grad():
        plan = s.plan([req], usvs, 0.0)
    assert plan.usv_of(4) == 0  # the nearest free USV serves it
    cmd = {k.usv_id: k for k in plan.commands}
    assert 2.0 < cmd[0].speed_m_s <= 5.0 + 1e-6  # the actor moves the serving USV (measured: 4.2-4.3 m/s)
    d_before = np.hypot(1000.0, 1000.0)
    d_after = np.hypot(*np.subtract(cmd[0].target_m, req.pos_m))
    # ... towards its UAV: a slot (90 s) at 5 m/s closes at most 450 m; the shipped actors close ~380 m.
    assert d_after < d_before - 200.0


def test_eval_charging_quick_reports_the_demonstrator(tmp_path: Path):
    """``seasar eval charging --quick``: Figs. 6-7 as PNG files, the tables with the demonstrator beside the
    four methods, and a one-line error for a bad flag."""
    out = tmp_path / "ev"
    env = dict(os.environ, OMP_NUM_THREADS="1")
    proc = subprocess.run(
        [sys.executable, "-m", "seasar", "eval", "charging", "--quick", "--worlds", "2", "--out", str(out)],
        capture_output=True,
        text=True,
        timeout=300,
        env=env,
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert (
        "ahead of its demonstrator" in proc.stdout
        and "| scs | iddpg | auction | assign | demo |" in proc.stdout
    )
    # the paired comparison: every method's ahead/level/behind counts add up to the three fleet sizes
    paired = proc.stdout.split("paired over the same 2 worlds")[1]
    tallies = re.findall(r"(OA|IDDPG|assignment|demonstrator) (\d+)/(\d+)/(\d+)", paired)
    assert len(tallies) == 12 and all(int(a) + int(b) + int(c) == 3 for _, a, b, c in tallies)
    assert paired.count("| 3 | ") == 3 and "SCS - demonstrator" in paired
    assert_drawn_png(out / "fig6_usv_energy.png")
    assert_drawn_png(out / "fig7_charging_energy.png")
    import json

    rows = json.loads((out / "results.json").read_text())["rows"]
    assert (
        sorted({r["method"] for r in rows}) == ["assign", "auction", "demo", "iddpg", "scs"]
        and len(rows) == 15
    )
    assert all(r["services"] > 0 for r in rows)
    bad = subprocess.run(
        [sys.executable, "-m", "seasar", "eval", "charging", "--worlds", "0"],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert bad.returncode == 2 and bad.stderr.count("\n") == 1 and "--worlds" in bad.stderr


def test_ship_refuses_a_policy_trained_without_matching(tmp_path: Path, monkeypatch, capsys):
    """``--ship`` copies only a policy the onboard scheduler can fly: one trained with ``assigner = "none"``
    stays in its run directory with a one-line error (the shipped files are redirected to tmp_path here, so
    a regression cannot overwrite the real ones)."""
    import seasar.autonomy.charging.scs as scs
    from seasar.cli import main

    cfg = tmp_path / "none.toml"
    cfg.write_text(TINY.replace("[env]\n", '[env]\nassigner = "none"\n'))
    monkeypatch.setattr(scs, "policy_path", lambda name: tmp_path / "shipped" / f"{name}.pt")
    out = tmp_path / "run"
    rc = main(["train", "scs", "--config", str(cfg), "--out", str(out), "--no-progress", "--ship"])
    err = capsys.readouterr().err
    assert rc == 2 and "without a matching step" in err and "not shipped" in err and err.count("\n") == 1
    assert (out / "policy.pt").exists() and not (tmp_path / "shipped").exists()
