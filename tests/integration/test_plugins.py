"""Policies as plugins (``docs/plugins.md``), as a user installs and flies one.

The template package of ``docs/plugin-template`` is built and installed by pip (no index, no build
isolation: nothing is downloaded) into a throwaway folder put on ``PYTHONPATH``, so the shared venv is not
changed and the folder goes with the test's temporary directory. ``seasar policies`` lists it with its
distribution, and ``seasar sitl --search spiral`` flies it: each UAV passes the corners of its spiral,
worked out here by hand from the policy's documented rule. A broken plugin (an entry point to a module that
does not exist) is one line and exit code 2 when asked for, and breaks neither ``--help`` nor the other
policies.
"""

from __future__ import annotations

import json
import math
import re
import shutil
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import pytest

from seasar.bridges.mcap_io import LogReader
from seasar.bridges.zenoh.codecs import decode_key
from tests.helpers import ROOT, seasar_process
from tests.unit.test_registry import fake_distribution

pytestmark = pytest.mark.timeout(600)

SPIRAL_HELP = "An Archimedean spiral out of each UAV's start, its turns one camera footprint apart."
# drift-piw's geometry, from its scenario file and the [search] defaults: the camera's footprint at 150 m
# with a 90 degree field of view is three 100 m cells, 300 m; a decision moves 500 m (step_m).
FOOTPRINT_M = 300.0
STEP_M = 500.0
FLIGHT = "--scenario drift-piw --uavs 2 --usvs 1 --duration-s 300 --lockstep --agents proc --base-port 0"


@pytest.fixture(scope="module")
def plugin_site(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Path]:
    """A folder holding the template package as pip installs it (a copy of the template is built, so
    that pip's build leaves nothing in the checkout); removed after the module's tests."""
    work = tmp_path_factory.mktemp("plugin")
    src = work / "seasar-spiral"
    shutil.copytree(
        ROOT / "docs" / "plugin-template", src, ignore=shutil.ignore_patterns("build", "*.egg-info")
    )
    site = work / "site"
    pip = [sys.executable, "-m", "pip", "install", "--no-deps", "--no-build-isolation", "--no-index"]
    r = subprocess.run(
        [*pip, "--quiet", "--target", str(site), str(src)], capture_output=True, text=True, timeout=300
    )
    assert r.returncode == 0, r.stdout + r.stderr
    assert (site / "seasar_spiral" / "spiral.py").is_file()
    yield site
    shutil.rmtree(work, ignore_errors=True)


def test_the_template_is_listed_with_its_distribution(
    plugin_site: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setenv("PYTHONPATH", str(plugin_site))
    r = seasar_process("policies", "--json")
    assert r.returncode == 0, r.stderr
    search = {e["name"]: e for e in json.loads(r.stdout)["search"]["entries"]}
    assert search["spiral"]["source"] == "seasar-spiral 0.1.0"
    assert search["spiral"]["help"] == SPIRAL_HELP
    assert search["lma"]["source"] == "built-in"
    r = seasar_process("policies")
    assert re.search(rf"^  spiral +seasar-spiral 0\.1\.0 +{re.escape(SPIRAL_HELP)}$", r.stdout, re.M), (
        r.stdout
    )
    r = seasar_process("sitl", "--help")
    assert r.returncode == 0 and "spiral from plugins" in " ".join(r.stdout.split()), r.stdout


def _telemetry(log: Path) -> dict[int, list[tuple[float, float]]]:
    """Each UAV's (north, east) positions, in the order logged."""
    tracks: dict[int, list[tuple[float, float]]] = {}
    for m in LogReader(log).messages():
        if re.fullmatch(r"sar/uav/\d+/telemetry", m.topic):
            msg = decode_key(m.topic, bytes(m.data))
            tracks.setdefault(msg.system_id, []).append((msg.north_m, msg.east_m))
    return tracks


def test_the_template_flies_its_spiral(
    plugin_site: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The spiral of ``docs/plugin-template``: r = a theta about the UAV's start, a = footprint / (2 pi),
    theta clockwise from north; after k decisions theta = sqrt(2 k step / a). Each UAV passes its first
    five corners (2500 m of the some 3 km it flies in 300 s) within 25 m."""
    monkeypatch.setenv("PYTHONPATH", str(plugin_site))
    log = tmp_path / "run.mcap"
    r = seasar_process("sitl", *FLIGHT.split(), "--search", "spiral", "--log", str(log), timeout_s=540)
    assert r.returncode == 0, r.stderr[-3000:]
    assert "(spiral / follow / follow)" in r.stdout, r.stdout[:500]
    tracks = _telemetry(log)
    assert sorted(tracks) == [1, 2]
    a_m = FOOTPRINT_M / (2 * math.pi)
    for uav, track in tracks.items():
        n0, e0 = track[0]  # on the ground at its start: where the policy's reset saw it
        for k in range(1, 6):
            theta = math.sqrt(2 * k * STEP_M / a_m)
            corner = (n0 + a_m * theta * math.cos(theta), e0 + a_m * theta * math.sin(theta))
            miss = min(math.hypot(n - corner[0], e - corner[1]) for n, e in track)
            assert miss <= 25.0, f"UAV {uav} passed corner {k} at {corner} no nearer than {miss:.0f} m"


def test_a_broken_plugin_is_one_line_and_breaks_nothing_else(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    table = {"broken": "seasar_no_such_module:Policy", "lma": "seasar_no_such_module:Lawnmower"}
    site = fake_distribution(tmp_path / "site", "seasar-broken", "0.1", {"seasar.search": table})
    monkeypatch.setenv("PYTHONPATH", str(site))
    cause = "cannot be imported: ModuleNotFoundError: No module named 'seasar_no_such_module'"
    ignored = (
        "search policy plugin 'lma' of seasar-broken 0.1 ignored: a built-in search policy has that name"
    )

    r = seasar_process("sitl", *FLIGHT.split(), "--search", "broken", "--no-log")
    assert (r.returncode, r.stdout) == (2, "")
    assert r.stderr == (
        "seasar: error: --search broken: search policy plugin 'broken' "
        f"(seasar-broken 0.1, seasar_no_such_module:Policy): {cause}\n"
    )
    for words in (["--help"], ["sitl", "--help"]):
        r = seasar_process(*words)
        assert r.returncode == 0 and "Traceback" not in r.stderr, r.stderr
    assert ignored in " ".join(r.stdout.split())  # sitl --help: the flag's help says it is left out
    r = seasar_process("policies")
    assert r.returncode == 0 and r.stderr == f"seasar policies: {ignored}\n", r.stderr
    assert re.search(rf"^  broken +seasar-broken 0\.1 +BROKEN: {re.escape(cause)}$", r.stdout, re.M), r.stdout
    assert re.search(r"^  lma +built-in ", r.stdout, re.M)
    flags = "--scenario drift-piw --uavs 1 --usvs 1 --duration-s 2 --lockstep --agents inproc --base-port 0"
    r = seasar_process("sitl", *flags.split(), "--search", "lma", "--no-log", timeout_s=240)
    assert r.returncode == 0, r.stderr[-3000:]
    assert "(lma / follow / follow)" in r.stdout, r.stdout[:500]
