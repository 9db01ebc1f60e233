"""The research studies (research/*.py) at small N, as a user runs them:
each prints its tables with a row per case and exits 0."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from tests.conftest import ROOT

pytestmark = pytest.mark.process  # each script is its own process, with a worker pool

CASES = {
    "robustness": (["--seeds", "2000-2001", "--sections", "latency"],
                   "| every tick, extra delay 0 s |"),
    "ablations": (["--seeds", "2000"], "| no obstacles |"),
    "window_path": (["--sets", "1", "--runs", "1", "--verify", "0", "--final", "0"],
                    "random sets meet every item on 1 seeds"),
    "comms_aware": (["--seeds", "0-1", "--sections", "sizes", "--cases",
                     "static world, 4 AUVs"], "| all |"),
    "safe_capture": (["--seeds", "0-1", "--cases", "open, loss 0.3", "--variants",
                      "plain,ca+layer", "--check"], "Acceptance: safe success"),
    # seed 3 of worlds_open without the sweep: the nearest AUV passes 12.5 m
    # from the target (with it, the run captures)
    "deflections": (["--seeds", "2000-2001"], "| dynamic | H = "),
    "near_misses": (["--family", "open", "--seeds", "3", "--set",
                     "controller.hap-iapf.sweep_spacing_m=0"], "1 failed of 1; 1 near misses"),
}


def research(name: str, *args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, str(ROOT / "research" / f"{name}.py"), *args],
                          capture_output=True, text=True, timeout=300, cwd=ROOT)


@pytest.mark.parametrize("name", list(CASES))
def test_a_research_study_runs_at_small_n(name: str) -> None:
    args, words = CASES[name]
    r = research(name, *args)
    assert r.returncode == 0, r.stderr
    assert words in r.stdout, r.stdout
    assert "|---" in r.stdout and "nan" not in r.stdout


@pytest.mark.parametrize("name", ["robustness", "ablations"])
def test_a_study_on_the_held_out_seeds_by_default_refuses_a_bad_seed_list(name: str) -> None:
    """Both default to seeds 2000-2099 (the gains were chosen on 0-299), and
    say which seeds their tables are on."""
    assert "2000-2099" in research(name, "--help").stdout
    r = research(name, "--seeds", "20x")
    assert r.returncode == 2 and "--seeds '20x'" in r.stderr, r.stderr
    assert "seeds 2000-2001" in research(name, "--seeds", "2000-2001", *(
        ["--sections", "latency"] if name == "robustness" else [])).stdout


def test_a_paired_study_keeps_its_runs_and_resumes(tmp_path: Path) -> None:
    args = ["--seeds", "0-1", "--cases", "open, loss 0.3", "--variants", "plain,ca+layer",
            "--out", str(tmp_path)]
    first = research("safe_capture", *args)
    assert first.returncode == 0, first.stderr
    folder = tmp_path / "open_loss_0.3"
    assert sorted(p.name for p in folder.iterdir()) == ["ca+layer", "plain"]
    assert (folder / "plain" / "study.json").exists()
    again = research("safe_capture", *args)
    assert again.returncode == 2 and "already holds a study" in again.stderr
    table = folder / "plain" / "runs.csv"
    table.write_text("".join(table.read_text().splitlines(keepends=True)[:-1]))
    resumed = research("safe_capture", *args, "--resume")
    assert resumed.returncode == 0, resumed.stderr
    assert resumed.stdout == first.stdout
