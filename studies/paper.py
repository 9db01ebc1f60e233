"""The paper's published figures (Tables 2-4), to print beside ours."""

from __future__ import annotations

from importlib import resources
from pathlib import Path

from auvhunt.scenarios.schema import Scenario, digest, load

# Table 4: calculation time for 100 runs (s), path length (m), heading
# deflections (times), completion time (steps); minimum obstacle distance
# from the text of sections 4.1-4.2 (m, single runs).
TABLE4: dict[str, dict[str, dict[str, float | None]]] = {
    "paper_static": {
        "hap-iapf": {"time_s": 119.78, "path_m": 57.4, "deflections": 4.12, "steps": 64,
                     "min_obstacle_m": 3.24},
        "apf": {"time_s": 112.25, "path_m": 60.4, "deflections": 5.38, "steps": 75,
                "min_obstacle_m": 4.30},
        "oapf": {"time_s": 162.63, "path_m": 59.4, "deflections": 4.50, "steps": 67,
                 "min_obstacle_m": None},
    },
    "paper_dynamic": {
        "hap-iapf": {"time_s": 126.00, "path_m": 111.7, "deflections": 4.50, "steps": 63,
                     "min_obstacle_m": 3.11},
        "apf": {"time_s": 117.71, "path_m": 118.4, "deflections": 7.75, "steps": 75,
                "min_obstacle_m": 4.82},
        "oapf": {"time_s": 177.33, "path_m": 108.1, "deflections": 5.50, "steps": 83,
                 "min_obstacle_m": None},
    },
}

# Tables 2-3: path length of each AUV over the obstacle window (m).
TABLE23 = {
    "paper_static": {"hap-iapf": [56.4, 62.8, 60.8, 52.0, 62.5, 50.8, 62.9, 50.7],
                     "apf": [61.1, 62.2, 62.0, 61.6, 59.7, 61.1, 61.2, 54.5]},
    "paper_dynamic": {"hap-iapf": [111.8, 98.2, 119.6, 107.0, 107.2, 117.7, 118.8, 113.6],
                      "apf": [115.4, 121.0, 121.5, 113.6, 120.0, 122.2, 123.0, 110.4]},
}


def scenario_path(name: str) -> Path:
    """A bundled scenario file by name."""
    return Path(str(resources.files("auvhunt.scenarios") / f"{name}.toml"))


# The seeds the presets' gains were chosen on (docs/paper-notes.md, open
# point 12): figures on them flatter; seeds 2000-2099 were not looked at.
CHOSEN_ON = range(0, 300)


def is_paper_world(sc: Scenario) -> bool:
    """Whether ``sc`` is one of the paper's worlds as its bundled file has it
    (any controller, any seed): only then do Table 4's values stand beside ours."""
    if sc.run.name not in TABLE4:
        return False
    paper = load(scenario_path(sc.run.name), {"fleet.controller": sc.fleet.controller,
                                              "run.seed": sc.run.seed})
    return digest(paper) == digest(sc)
