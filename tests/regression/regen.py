"""Regenerate the golden logs and print what changed: ``.venv/bin/python -m tests.regression.regen``."""

from __future__ import annotations

import shutil
import sys
import tempfile
from pathlib import Path

from tests.regression.cases import CASES, GOLDEN_DIR
from tests.regression.golden import diff_messages, diff_metrics, fly, messages, metrics_dict


def main() -> int:
    GOLDEN_DIR.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix="seasar-golden-"))
    for case in CASES:
        new = tmp / case.path.name
        fly(case, new)
        if case.path.exists():
            changes = diff_messages(messages(case.path), messages(new))
            changes += diff_metrics(metrics_dict(case.path), metrics_dict(new))
            print(f"{case.name}: " + ("unchanged" if not changes else f"{len(changes)} changes"))
            for line in changes:
                print("   " + line)
        else:
            print(f"{case.name}: new golden")
        shutil.copyfile(new, case.path)
        print(f"   {case.path} ({case.path.stat().st_size / 1024:.0f} KiB)")
    total = sum(c.path.stat().st_size for c in CASES)
    print(f"goldens: {total / 2**20:.2f} MiB in all")
    return 0


if __name__ == "__main__":
    sys.exit(main())
