"""The house: one import namespace, and layers that import only downwards."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from tests.conftest import ROOT

# pip and lint-imports run as processes; on one xdist worker with
# test_plugin_package.py: pip builds in the source tree (build/), one at a time
pytestmark = [pytest.mark.process, pytest.mark.xdist_group("source_builds")]

LINT_IMPORTS = Path(sys.executable).with_name("lint-imports")


@pytest.fixture(scope="module")
def installed(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The package as ``pip install .`` lays it out, in a folder of its own."""
    target = tmp_path_factory.mktemp("site")
    r = subprocess.run([sys.executable, "-m", "pip", "install", "--quiet", "--no-deps",
                        "--no-build-isolation", "--target", str(target), str(ROOT)],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    return target


def lint_imports(site: Path) -> subprocess.CompletedProcess:
    return subprocess.run([str(LINT_IMPORTS), "--no-cache", str(ROOT / "pyproject.toml")],
                          cwd=site, env={"PYTHONPATH": str(site), "PATH": "/usr/bin:/bin"},
                          capture_output=True, text=True, timeout=300)


def test_one_top_level_package(installed: Path) -> None:
    (info,) = installed.glob("auvhunt-*.dist-info")
    assert (info / "top_level.txt").read_text().split() == ["auvhunt"]
    assert sorted(p.name for p in installed.iterdir() if not p.name.endswith(
        ".dist-info") and p.name != "bin") == ["auvhunt"]
    probe = ("import importlib.util as u; import auvhunt.world.world, auvhunt.fleet.bus; "
             "print([n for n in ('world', 'agents', 'channel', 'scenarios') "
             "if u.find_spec(n)])")
    r = subprocess.run([sys.executable, "-c", probe], cwd=installed.parent,
                       env={"PYTHONPATH": str(installed)}, capture_output=True, text=True,
                       timeout=60)
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == "[]"  # `import world` fails outside the tree


def test_the_layer_contracts_hold(installed: Path) -> None:
    r = lint_imports(installed)
    assert r.returncode == 0, r.stdout + r.stderr
    assert "4 kept, 0 broken" in r.stdout


def test_the_command_line_reaching_past_the_api_breaks_its_contract(installed: Path,
                                                                    tmp_path: Path) -> None:
    import shutil

    site = tmp_path / "site"
    shutil.copytree(installed / "auvhunt", site / "auvhunt")
    cli = site / "auvhunt" / "cli" / "__init__.py"
    cli.write_text(cli.read_text() + "\nimport auvhunt.studies.sweep  # past the API\n")
    r = lint_imports(site)
    assert r.returncode == 1, r.stdout
    assert "The command line is a thin layer: it imports the API only BROKEN" in r.stdout
    assert "auvhunt.cli -> auvhunt.studies.sweep" in r.stdout


def test_an_upward_import_breaks_the_layers(installed: Path, tmp_path: Path) -> None:
    import shutil

    site = tmp_path / "site"
    shutil.copytree(installed / "auvhunt", site / "auvhunt")
    model = site / "auvhunt" / "world" / "world.py"
    model.write_text(model.read_text() + "\nimport auvhunt.fleet.bus  # upward\n")
    r = lint_imports(site)
    assert r.returncode == 1, r.stdout
    assert "Layers: interfaces > studies > fleet > engine > model > spec BROKEN" in r.stdout
    assert "auvhunt.world.world -> auvhunt.fleet.bus" in r.stdout
    # the model now reaches Zenoh (and the clock) through the fleet: no longer pure
    assert ("The model is pure: no clock, no processes, no network, no figures BROKEN"
            in r.stdout)
