"""``seasar train drift``: its one-line errors on bad input (the training itself: tests/unit/test_drift_train.py)."""

from __future__ import annotations

from pathlib import Path

import pytest

from tests.helpers import seasar_process

pytestmark = pytest.mark.timeout(120)


@pytest.mark.parametrize(
    ("toml", "args", "message"),
    [
        (None, ["--config", "/nonexistent/drift.toml"], "/nonexistent/drift.toml: no such file"),
        ('algorithm = "ppo"\n', [], "algorithm: must be one of maac, maddpg"),
        ("nope = 1\n", [], "nope: unknown key"),
        ('[mix]\nfamilies = ["paper"]\n', ["--rounds", "1"], "case family 'paper' has no [sar] case"),
        (None, ["--algo", "ppo"], "invalid choice: 'ppo'"),
    ],
)
def test_train_drift_bad_input_is_one_line(
    tmp_path: Path, toml: str | None, args: list[str], message: str
) -> None:
    if toml is not None:
        (tmp_path / "cfg.toml").write_text(toml)
        args = ["--config", str(tmp_path / "cfg.toml"), *args]
    r = seasar_process(
        "train", "drift", *args, "--run-dir", str(tmp_path / "run"), "--no-progress", timeout_s=90
    )
    assert r.returncode == 2, r.stderr
    assert message in r.stderr and "Traceback" not in r.stderr
    assert len(r.stderr.strip().splitlines()) <= 2  # argparse adds its usage line
