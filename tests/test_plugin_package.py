"""The example plugin package (examples/pursuit), installed in a fresh venv
beside auvhunt, through every path a study takes: run, a 2-job sweep, a Dask
sweep on a real scheduler and workers, a launched fleet, and the check."""

from __future__ import annotations

import csv
import json
import subprocess
import sys
import sysconfig
from pathlib import Path

import pytest

from tests.conftest import ROOT, STATIC
from tests.dask_cluster import Cluster

# on one xdist worker with test_layers.py: pip builds in a source tree (build/)
pytestmark = [pytest.mark.process, pytest.mark.xdist_group("source_builds")]
EXAMPLE = ROOT / "examples" / "pursuit"
SWEEP = ["sweep", str(STATIC), "--controllers", "pursuit", "--vary",
         "controller.pursuit.gain=0.3,0.6", "--runs", "3", "--no-progress"]


@pytest.fixture(scope="module")
def python(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A fresh venv that sees this environment's packages (auvhunt and its
    dependencies: no network here) and holds the example plugin, built as a
    wheel and installed into it alone."""
    root = tmp_path_factory.mktemp("plugin") / "venv"
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(root)], check=True,
                   timeout=300)  # pip and setuptools: this environment's, below
    py = root / "bin" / "python"
    site = subprocess.run([str(py), "-c", "import sysconfig; print(sysconfig.get_paths()"
                           "['purelib'])"], check=True, capture_output=True, text=True,
                          timeout=60).stdout.strip()
    # addsitedir, not a bare path: the editable auvhunt's own .pth must run too
    here = sysconfig.get_paths()["purelib"]
    Path(site, "auvhunt-env.pth").write_text(f"import site; site.addsitedir({here!r})\n")
    subprocess.run([str(py), "-m", "pip", "install", "--quiet", "--no-deps",
                    "--no-build-isolation", "--no-index", str(EXAMPLE)], check=True,
                   timeout=300, capture_output=True)
    return py


def auvhunt(py: Path, *args: str) -> subprocess.CompletedProcess:
    return subprocess.run([str(py), "-m", "auvhunt", *args], cwd=ROOT, capture_output=True,
                          text=True, timeout=600)


def table(out: Path) -> list[tuple]:
    return sorted(tuple((k, v) for k, v in r.items() if k != "compute_time_s")
                  for r in csv.DictReader((out / "runs.csv").open()))


def test_the_installed_plugin_is_found_listed_and_passes_the_check(python: Path) -> None:
    r = auvhunt(python, "plugins")
    assert r.returncode == 0 and "controller pursuit: auvhunt-pursuit 0.1.0, 4 keys" in \
        r.stdout, r.stdout + r.stderr
    keys = auvhunt(python, "keys").stdout
    assert "`controller.pursuit.gain` | 1/s | `0.5` | (auvhunt-pursuit controller " \
           "'pursuit') Gain on the radial error" in keys
    r = auvhunt(python, "check", "controller", "pursuit")
    assert r.returncode == 0, r.stdout + r.stderr
    lines = r.stdout.splitlines()
    assert lines[0] == "controller 'pursuit': passes" and len(lines) == 7
    assert all(line.startswith("ok ") for line in lines[1:])
    # the environment without the package does not know the name
    r = subprocess.run([sys.executable, "-m", "auvhunt", "validate", str(STATIC), "--set",
                        "fleet.controller=pursuit"], cwd=ROOT, capture_output=True,
                       text=True, timeout=120)
    assert r.returncode == 2 and "is that package installed on this host?" in r.stderr


def test_the_plugin_runs_in_process_in_a_pool_on_dask_and_as_a_fleet(
        python: Path, tmp_path: Path) -> None:
    r = auvhunt(python, "run", str(STATIC), "--controller", "pursuit", "--set",
                "controller.pursuit.gain=0.6", "--out", str(tmp_path / "run"))
    assert r.returncode == 0, r.stderr
    run = json.loads((tmp_path / "run" / "metrics.json").read_text())
    assert run["controller"] == "pursuit" and run["steps"] > 0

    r = auvhunt(python, *SWEEP, "--jobs", "2", "--out", str(tmp_path / "pool"))
    assert r.returncode == 0, r.stderr
    pool = table(tmp_path / "pool")
    assert len(pool) == 6
    row = next(dict(t) for t in pool if dict(t)["seed"] == "0"
               and dict(t)["controller.pursuit.gain"] == "0.6")
    assert float(row["path_length_m"]) == pytest.approx(run["path_length_m"])

    with Cluster(tmp_path, python=str(python)) as cluster:
        r = auvhunt(python, *SWEEP, "--cluster", cluster.address, "--out",
                    str(tmp_path / "dask"))
    assert r.returncode == 0, r.stderr
    assert table(tmp_path / "dask") == pool

    r = auvhunt(python, "launch", str(STATIC), "--set", "fleet.controller=pursuit",
                "--set", "controller.pursuit.gain=0.6", "--out", str(tmp_path / "fleet"))
    assert r.returncode == 0, r.stderr
    fleet = json.loads((tmp_path / "fleet" / "metrics.json").read_text())
    assert fleet["runtime"] == "distributed" and fleet["controller"] == "pursuit"
    for key in ("completion_step", "path_length_m", "steps", "heading_deflections"):
        assert fleet[key] == run[key], key
