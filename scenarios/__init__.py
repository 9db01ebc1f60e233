"""What a scenario is: the typed schema, its loading and validation, the
fleet's start layout and the random streams derived from the seed; and the
bundled scenario files (``paper_static.toml``, ``paper_dynamic.toml``,
``acoustic_static.toml``)."""

from auvhunt.scenarios.schema import (
    CONTROLLERS,
    Scenario,
    ScenarioError,
    from_dict,
    load,
    to_dict,
)

__all__ = ["CONTROLLERS", "Scenario", "ScenarioError", "from_dict", "load", "to_dict"]
