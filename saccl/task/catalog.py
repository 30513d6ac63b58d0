"""Scenario files and the built-in catalogue: names, paths, ``load_scenario`` and ``save_scenario``.

A file holds a ``Scenario`` (``saccl.task.scenario``) or, with ``kind: family``, a ``SiteFamily``
(``saccl.task.family``); both load through ``load_scenario`` and sample ``Case``s the same way.
"""

from __future__ import annotations

import os
from importlib import resources
from pathlib import Path
from typing import Any

from saccl.config import ConfigError, load_file, save_file
from saccl.task.family import SiteFamily
from saccl.task.scenario import MAX_SOURCES, Scenario

__all__ = [
    "Site",
    "builtin_scenarios",
    "is_scenario_path",
    "load_scenario",
    "replay_scenario",
    "save_scenario",
    "scenario_stem",
]

Site = Scenario | SiteFamily
"""What a scenario file or name gives: one site's ranges, or a family of sites."""


_SUFFIXES = (".yaml", ".yml", ".json")


def _builtin_dir() -> Any:
    return resources.files("saccl").joinpath("scenarios")


def builtin_scenarios() -> tuple[str, ...]:
    """The names of the built-in scenarios (the YAML files in ``saccl/scenarios/``)."""
    return tuple(
        sorted(p.name[: -len(".yaml")] for p in _builtin_dir().iterdir() if p.name.endswith(".yaml"))
    )


def is_scenario_path(name_or_path: str | Path) -> bool:
    """A ``Path``, or a string with a path separator or a scenario file suffix: a file, not a built-in name."""
    text = str(name_or_path)
    return (
        isinstance(name_or_path, Path)
        or Path(text).suffix.lower() in _SUFFIXES
        or "/" in text
        or os.sep in text
    )


def scenario_stem(name_or_path: str | Path) -> str:
    """The name a scenario goes by in run and report names: a built-in name itself, a file its stem."""
    return Path(name_or_path).stem if is_scenario_path(name_or_path) else str(name_or_path)


def load_scenario(name_or_path: str | Path) -> Site:
    """A built-in scenario by name (``"free"``, ``"fixed"``, ``"world"``, ...) or one from a .yaml/.yml/.json file
    (a ``SiteFamily`` when the file says ``kind: family``).

    A ``Path``, or a string with a path separator or a file suffix, is read as a file.

    Raises:
        ConfigError: an unknown name (listing the valid ones), or a file that is missing, malformed
            or invalid (naming the file and the field).
    """
    text = str(name_or_path)
    if is_scenario_path(name_or_path):
        return _load_scenario_file(Path(name_or_path))
    names = builtin_scenarios()
    if text not in names:
        raise ConfigError(
            f"unknown scenario {text!r}; valid names: {', '.join(names)} "
            f"(or a path to a {'/'.join(_SUFFIXES)} file)"
        )
    with resources.as_file(_builtin_dir().joinpath(f"{text}.yaml")) as path:
        return _load_scenario_file(Path(path))


def _load_scenario_file(path: Path) -> Site:
    data = load_file(path)
    try:
        if data.get("kind") == "family":
            family = SiteFamily.from_dict(data)
            family.check_sampling()
            return family
        scenario = Scenario.from_dict(data)
        if scenario.field is not None:  # a relative survey path is read beside the scenario file
            object.__setattr__(scenario, "field", scenario.field.with_base_dir(Path(path).resolve().parent))
        scenario.check_sampling()
        return scenario
    except ConfigError as err:
        raise err.in_file(path) from None


def save_scenario(scenario: Site, path: str | Path) -> Path:
    """Write ``scenario`` as YAML or JSON (by suffix), in the format ``load_scenario`` reads."""
    return save_file(scenario, path)


def replay_scenario(several: bool = False) -> Scenario:
    """The scenario of an env that only replays given cases (evaluation, recording): ``free``, or with
    ``several`` one that admits cases of 0 to ``MAX_SOURCES`` sources (the cases bring everything else)."""
    if several:
        return Scenario.from_dict({"name": "any_sources", "source": {"count": [0, MAX_SOURCES]}})
    return load_scenario("free")
