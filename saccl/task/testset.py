"""Test sets: a fixed, versioned list of cases that every method is judged on.

A test set is a JSON file (format ``saccl-testset``, version 1; the full description is in
``docs/evaluation.md``)::

    {
      "format": "saccl-testset",
      "version": 1,
      "name": "unknown",
      "description": "...",
      "generator": {...},                      # provenance: scenario(s), seed, groups (free-form)
      "cases": [
        {"id": "unknown-000", "group": "mu_0.1cm", "seed": 123456,
         "case": {"arena": [20.0, 20.0], "source_xy": [x, y], "intensity_cpm": 5520.0,
                  "background_cpm": 20.0, "start_xy": [x, y], "start_yaw": 0.3,
                  "success_radius_m": 0.5, "max_steps": 150, "dwell_s": 1.0,
                  "obstacles": [{"center": [x, y], "size": [sx, sy], "yaw": 0.0,
                                 "mu_per_m": 10.0, "height": 1.0, "known": true, "name": "fixed_west"}],
                  "scenario": "unknown"}},
        ...
      ]
    }

``case`` is exactly ``saccl.task.scenario.Case.to_dict()`` (metres, radians, CPM, m^-1; ``"inf"`` for a full
block), so ``env.reset(seed=entry.seed, options={"case": entry.case})`` replays it exactly. ``seed`` is the
measurement-noise seed of the case's first (deterministic-policy) episode; ``group`` is the subgroup a
report breaks results down by.

Loading checks everything and names the case and the field on error, e.g.
``eval/testsets/x.json: cases[3] (id 'x-003'): case.obstacles[0].mu_per_m: must be >= 0 (inf allowed)``.
Unlike ``Case.from_dict``, a test-set case must spell out every field that matters (no silent defaults
for ``known``, ``mu``, ``yaw``...): only ``scenario`` (provenance) and an obstacle's ``height`` and
``name`` may be left out.

Generation: ``generate_testset(name, [GroupSpec(...), ...], seed)`` samples every group from its scenario
(with dotted overrides, e.g. ``{"unknown_obstacles.mu_per_m": 10.0}``) using one child seed per group,
so the cases of one group do not depend on the others. ``shipped_testset(name)`` builds any shipped
set (``eval/testsets/*.json``). No MuJoCo here.
"""

from __future__ import annotations

import math
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from saccl import paths
from saccl.config import ConfigError, load_file, override, required_in_files, to_json, to_plain
from saccl.safeio import safe_name, short
from saccl.task.catalog import load_scenario
from saccl.task.family import SiteFamily
from saccl.task.scenario import Case, Obstacle, Scenario

__all__ = [
    "FORMAT",
    "VERSION",
    "PAPER_TESTSETS",
    "MULTI_TESTSETS",
    "SHIPPED_TESTSETS",
    "SITES_TESTSETS",
    "SNR_BANDS",
    "GroupSpec",
    "TestCase",
    "TestSet",
    "generate_testset",
    "load_testset",
    "replica_seed",
    "resolve_testset_path",
    "save_testset",
    "shipped_testset",
    "testset_from_dict",
]

FORMAT = "saccl-testset"
MAX_SNR_DRAWS = 10_000
"""Cases drawn per accepted case of a group with an SNR band, at most."""
MAX_TESTSET_BYTES = 64 * 1024 * 1024
"""Largest test-set file read (about 60,000 cases)."""
VERSION = 1

_TOP_KEYS = {"format", "version", "name", "description", "generator", "cases"}
_TOP_REQUIRED = {"format", "version", "name", "cases"}
_ENTRY_KEYS = {"id", "group", "seed", "case"}
_CASE_REQUIRED = required_in_files(Case)
_OBSTACLE_REQUIRED = required_in_files(Obstacle)  # mu_per_m may be given as mu_per_cm
_SEED_MAX = 2**63 - 1


# ---------------------------------------------------------------------------------------------- types
@dataclass(frozen=True)
class TestCase:
    """One entry of a test set: a case with its id, subgroup and noise seed."""

    __test__ = False  # not a pytest class

    id: str
    """Unique within the set, e.g. ``"fixed-007"``; names the per-case outputs (CSV rows, .rrd files)."""
    group: str
    """Subgroup label for reports (e.g. ``"mu_0.1cm"``); ``"all"`` when the set has one group."""
    seed: int
    """Measurement-noise seed of the first episode: ``env.reset(seed=seed, options={"case": case})``."""
    case: Case
    """The episode itself."""


@dataclass(frozen=True)
class TestSet:
    """A named, ordered list of ``TestCase``s plus free-form provenance."""

    __test__ = False

    name: str
    cases: tuple[TestCase, ...]
    description: str = ""
    generator: Mapping[str, Any] = field(default_factory=dict)
    """How the set was made (scenario dicts, seed, group sizes); not used for evaluation."""

    def __len__(self) -> int:
        return len(self.cases)

    def __iter__(self) -> Iterator[TestCase]:
        return iter(self.cases)

    def __getitem__(self, index: int) -> TestCase:
        return self.cases[index]

    @property
    def several_sources(self) -> bool:
        """Whether some case holds other than one source (0 or several)."""
        return any(len(e.case.sources) != 1 for e in self.cases)

    @property
    def groups(self) -> tuple[str, ...]:
        """The subgroup labels in order of first appearance."""
        return tuple(dict.fromkeys(c.group for c in self.cases))

    def subset(self, indices: Sequence[int]) -> TestSet:
        """The cases at ``indices`` (in that order), same name and provenance."""
        return TestSet(self.name, tuple(self.cases[i] for i in indices), self.description, self.generator)

    def to_dict(self) -> dict[str, Any]:
        """The file's JSON object (strict JSON: infinities as ``"inf"``)."""
        return {
            "format": FORMAT,
            "version": VERSION,
            "name": self.name,
            "description": self.description,
            "generator": to_plain(dict(self.generator)),
            "cases": [
                {"id": c.id, "group": c.group, "seed": c.seed, "case": c.case.to_dict()} for c in self.cases
            ],
        }


def replica_seed(seed: int, replica: int) -> int:
    """The noise seed of a case's ``replica``-th episode: ``seed`` itself for replica 0, otherwise a
    well-mixed seed derived from (seed, replica)."""
    if replica == 0:
        return int(seed)
    return int(np.random.SeedSequence([int(seed), int(replica)]).generate_state(1, np.uint64)[0] >> 1)


# ---------------------------------------------------------------------------------------------- loading
def _fail(message: str, path: str = "", source: str = "") -> ConfigError:
    return ConfigError(message, path, source)


def _check_case_dict(raw: Any, where: str) -> None:
    """The strictness on top of ``Case.from_dict``: every field that matters must be present."""
    if not isinstance(raw, Mapping):
        raise _fail(f"expected a mapping, got {type(raw).__name__}", where)
    # The sources: either the single-source keys (the format before several) or the list.
    one = ("source_xy", "intensity_cpm")
    missing = [k for k in _CASE_REQUIRED if k not in raw and k != "sources"]
    if "sources" not in raw and not any(k in raw for k in one):
        missing.append("sources (or source_xy and intensity_cpm)")
    elif "sources" not in raw:
        missing += [k for k in one if k not in raw]
    if missing:
        raise _fail(f"missing required field(s): {', '.join(missing)}", where)
    obstacles = raw["obstacles"]
    if not isinstance(obstacles, list):
        raise _fail(f"expected a list, got {type(obstacles).__name__}", f"{where}.obstacles")
    for j, ob in enumerate(obstacles):
        here = f"{where}.obstacles[{j}]"
        if not isinstance(ob, Mapping):
            raise _fail(f"expected a mapping, got {type(ob).__name__}", here)
        missing = [
            "mu_per_m (or mu_per_cm)" if k == "mu_per_m" else k
            for k in _OBSTACLE_REQUIRED
            if k not in ob and not (k == "mu_per_m" and "mu_per_cm" in ob)
        ]
        if missing:
            raise _fail(f"missing required field(s): {', '.join(missing)}", here)


def _int_field(value: Any, path: str) -> int:
    if isinstance(value, bool) or not isinstance(value, int):
        raise _fail(f"expected an integer, got {value!r}", path)
    if not 0 <= value <= _SEED_MAX:
        raise _fail(f"must be in [0, 2^63 - 1], got {value}", path)
    return value


def _str_field(value: Any, path: str, *, nonempty: bool = True) -> str:
    if not isinstance(value, str):
        raise _fail(f"expected a string, got {short(value)}", path)
    if nonempty and not value.strip():
        raise _fail("must not be empty", path)
    return value


def _safe(value: Any, path: str, source: str = "") -> str:
    """A name or id that becomes part of a file name (``saccl.safeio.safe_name``)."""
    try:
        return safe_name(value)
    except ConfigError as err:
        raise _fail(err.message, path, source) from None


def testset_from_dict(data: Any, source: str = "") -> TestSet:
    """A validated ``TestSet`` from the file's JSON object.

    Raises:
        ConfigError: naming the source file, the case (index and id) and the field.
    """
    if not isinstance(data, Mapping):
        raise _fail(f"the top level must be a mapping, got {type(data).__name__}", source=source)
    unknown = sorted(set(data) - _TOP_KEYS)
    if unknown:
        raise _fail(f"unknown key(s) {unknown}; valid: {', '.join(sorted(_TOP_KEYS))}", source=source)
    missing = sorted(_TOP_REQUIRED - set(data))
    if missing:
        raise _fail(f"missing required key(s): {', '.join(missing)}", source=source)
    if data["format"] != FORMAT:
        raise _fail(f"expected {FORMAT!r}, got {short(data['format'])}", "format", source)
    if data["version"] != VERSION or isinstance(data["version"], bool):
        raise _fail(
            f"unsupported version {short(data['version'])}; this saccl reads version {VERSION}",
            "version",
            source,
        )
    name = _safe(data["name"], "name", source)
    description = _str_field(data.get("description", ""), "description", nonempty=False)
    generator = data.get("generator", {})
    if not isinstance(generator, Mapping):
        raise _fail(f"expected a mapping, got {type(generator).__name__}", "generator", source)
    raw_cases = data["cases"]
    if not isinstance(raw_cases, list) or not raw_cases:
        raise _fail("expected a non-empty list of cases", "cases", source)

    cases: list[TestCase] = []
    seen: dict[str, int] = {}
    for i, entry in enumerate(raw_cases):
        label = f"cases[{i}]"
        if isinstance(entry, Mapping) and isinstance(entry.get("id"), str):
            label = f"cases[{i}] (id {short(entry['id'], 60)})"
        try:
            if not isinstance(entry, Mapping):
                raise _fail(f"expected a mapping, got {type(entry).__name__}")
            unknown = sorted(set(entry) - _ENTRY_KEYS)
            if unknown:
                raise _fail(f"unknown key(s) {unknown}; valid: {', '.join(sorted(_ENTRY_KEYS))}")
            missing = sorted(_ENTRY_KEYS - set(entry))
            if missing:
                raise _fail(f"missing required key(s): {', '.join(missing)}")
            case_id = _safe(entry["id"], "id")  # names recordings and videos
            if case_id in seen:
                raise _fail(f"duplicate id (also cases[{seen[case_id]}])", "id")
            group = _str_field(entry["group"], "group")
            seed = _int_field(entry["seed"], "seed")
            _check_case_dict(entry["case"], "case")
            case = Case.from_dict(entry["case"], "case")
        except ConfigError as err:
            raise ConfigError(err.message, f"{label}: {err.path}" if err.path else label, source) from None
        seen[case_id] = i
        cases.append(TestCase(case_id, group, seed, case))
    return TestSet(name=name, cases=tuple(cases), description=description, generator=dict(generator))


def resolve_testset_path(name_or_path: str | Path) -> Path:
    """``"free"``/``"fixed"``/``"unknown"`` (or another ``SHIPPED_TESTSETS`` name) -> the shipped ``eval/testsets/<name>.json`` (in a source
    checkout); anything else is a path."""
    text = str(name_or_path)
    if text in SHIPPED_TESTSETS and not Path(text).exists():
        path = shipped_testsets_dir() / f"{text}.json"
        if not path.is_file():
            raise ConfigError(f"shipped test set {text!r} not found at {path} (needs a source checkout)")
        return path
    plain_name = Path(text).suffix == "" and Path(text).name == text and text not in ("", ".", "..")
    if plain_name and not Path(text).exists():
        path = shipped_testsets_dir() / f"{text}.json"
        if path.is_file():  # a shipped set made otherwise (real_scene)
            return path
        names = sorted(p.stem for p in shipped_testsets_dir().glob("*.json"))
        raise ConfigError(
            f"unknown test set: neither a shipped one ({', '.join(names) or 'none here'}) nor a .json file",
            "",
            text,
        )
    return Path(name_or_path)


def shipped_testsets_dir() -> Path:
    """``eval/testsets/`` of the source checkout this module lives in."""
    return paths.testsets_dir()


def load_testset(name_or_path: str | Path) -> TestSet:
    """Read and validate a test-set JSON file (or a shipped one by name).

    Raises:
        ConfigError: the file is missing or malformed, or a case has a bad field (message names the
            file, the case index and id, and the field path).
    """
    path = resolve_testset_path(name_or_path)
    if path.is_dir():
        raise ConfigError("a folder, not a test-set file", source=str(path))
    if path.suffix.lower() != ".json":
        raise ConfigError(f"a test set is a .json file, got {path.suffix!r}", source=str(path))
    data = load_file(path, max_bytes=MAX_TESTSET_BYTES)
    return testset_from_dict(data, source=str(path))


def save_testset(testset: TestSet, path: str | Path) -> Path:
    """Write ``testset`` as strict JSON: the header fields one per line, then one line per case (and per
    generator group), so diffs show which case changed. Floats keep full ``repr`` precision."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    data = testset.to_dict()

    def dump(value: Any) -> str:
        return to_json(value, indent=None, separators=(", ", ": "))

    gen = dict(data["generator"])
    groups = gen.pop("groups", None)
    gen_lines = [f"  {dump(k)}: {dump(v)}" for k, v in gen.items()]
    if groups is not None:
        gen_lines.append('  "groups": [\n' + ",\n".join(f"   {dump(g)}" for g in groups) + "\n  ]")
    lines = [
        "{",
        f' "format": {dump(data["format"])},',
        f' "version": {dump(data["version"])},',
        f' "name": {dump(data["name"])},',
        f' "description": {dump(data["description"])},',
        ' "generator": {' + ("\n" + ",\n".join(gen_lines) + "\n }" if gen_lines else "}") + ",",
        ' "cases": [',
        ",\n".join(f"  {dump(c)}" for c in data["cases"]),
        " ]",
        "}",
    ]
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return path


# ---------------------------------------------------------------------------------------------- generation
@dataclass(frozen=True)
class GroupSpec:
    """One subgroup of a generated test set."""

    label: str
    """Subgroup label written into every case (``group``)."""
    n_cases: int
    """How many cases, >= 1."""
    scenario: str | Scenario | SiteFamily
    """A built-in scenario name, a scenario file, a ``Scenario`` or a ``SiteFamily``."""
    overrides: Mapping[str, Any] = field(default_factory=dict)
    """Dotted overrides of the scenario (``saccl.config.override``), e.g.
    ``{"unknown_obstacles.mu_per_m": 10.0, "min_start_source_distance_m": 1.0}``."""

    snr: tuple[float, float] | None = None
    """Keep only cases whose start SNR (``Case.snr``) lies in ``[lo, hi)`` (``hi`` may be inf), by
    rejection; None = every case."""

    def __post_init__(self) -> None:
        if self.snr is not None:
            lo, hi = (float(v) for v in self.snr)
            if not (0.0 <= lo < hi) or math.isnan(hi):
                raise ValueError(f"group {self.label!r}: snr needs 0 <= lo < hi, got {self.snr!r}")
            object.__setattr__(self, "snr", (lo, hi))

    def accepts(self, case: Case) -> bool:
        """Whether ``case`` belongs to this group (its SNR band)."""
        return self.snr is None or self.snr[0] <= case.snr < self.snr[1]

    def resolved(self) -> Scenario | SiteFamily:
        sc = (
            self.scenario
            if isinstance(self.scenario, (Scenario, SiteFamily))
            else load_scenario(self.scenario)
        )
        return override(sc, dict(self.overrides)) if self.overrides else sc


def generate_testset(
    name: str,
    groups: Sequence[GroupSpec],
    seed: int,
    *,
    description: str = "",
) -> TestSet:
    """Sample a test set: each group from its own child of ``SeedSequence(seed)``.

    Case ids are ``<name>-<index:03d>`` in file order (groups one after another). The noise seed of each
    case is drawn from the group's stream too, so the whole file is a function of (scenarios, seed).
    """
    safe_name(name, "name")
    if not groups:
        raise ValueError("generate_testset needs at least one group")
    if len({g.label for g in groups}) != len(groups):
        raise ValueError(f"group labels must be unique, got {[g.label for g in groups]}")
    children = np.random.SeedSequence(int(seed)).spawn(len(groups))
    cases: list[TestCase] = []
    provenance_groups = []
    for spec, child in zip(groups, children, strict=True):
        if spec.n_cases < 1:
            raise ValueError(f"group {spec.label!r}: n_cases must be >= 1, got {spec.n_cases}")
        scenario = spec.resolved()
        case_rng, seed_rng = (np.random.default_rng(s) for s in child.spawn(2))
        for _ in range(spec.n_cases):
            for _ in range(MAX_SNR_DRAWS):
                case = scenario.sample_case(case_rng)
                if spec.accepts(case):
                    break
            else:
                raise ValueError(
                    f"group {spec.label!r}: no case with SNR in [{spec.snr[0]:g}, {spec.snr[1]:g}) in "
                    f"{MAX_SNR_DRAWS} draws from scenario {scenario.name!r}"
                )
            noise_seed = int(seed_rng.integers(0, 2**31 - 1))
            cases.append(TestCase(f"{name}-{len(cases):03d}", spec.label, noise_seed, case))
        provenance_groups.append(
            {
                "label": spec.label,
                "n_cases": spec.n_cases,
                "scenario": scenario.name,
                "overrides": dict(spec.overrides),
                **({"snr": list(spec.snr)} if spec.snr is not None else {}),
                "scenario_dict": scenario.to_dict(),
            }
        )
    generator = {
        "tool": "saccl.task.testset.generate_testset",
        "seed": int(seed),
        "groups": provenance_groups,
    }
    return TestSet(name=name, cases=tuple(cases), description=description, generator=generator)


# ---------------------------------------------------------------------------------------------- the paper's protocols
#: Least start-to-source distance of the shipped sets, m: twice the success radius, so that no case is
#: solved at step 0. (The built-in scenarios leave it at 0.)
PAPER_MIN_START_SOURCE_M = 1.0

#: The three shipped protocols: name -> (seed, groups, description). The ``unknown`` split follows the
#: paper's Table 6: 30 cases at 0.1 cm^-1 and 50 at 0.2 cm^-1; the paper leaves 20 of its 100 cases
#: unexplained, which we draw uniformly from the training range 0.1-0.2 cm^-1 (its overall 93% with
#: 96.67% of 30 and 90% of 50 implies 19 of those 20 succeeded).
PAPER_TESTSETS: dict[str, tuple[int, tuple[GroupSpec, ...], str]] = {
    "free": (
        20240001,
        (GroupSpec("all", 100, "free", {"min_start_source_distance_m": PAPER_MIN_START_SOURCE_M}),),
        "Paper protocol, obstacle-free field (Appendix 1, Table 8): 100 cases, source anywhere, "
        "start x in [0, 20] m, y in [0, 5] m.",
    ),
    "fixed": (
        20240002,
        (GroupSpec("all", 100, "fixed", {"min_start_source_distance_m": PAPER_MIN_START_SOURCE_M}),),
        "Paper protocol, two fixed known obstacles at 0.1 cm^-1 (section IV.1, Table 5): 100 cases.",
    ),
    "unknown": (
        20240003,
        (
            GroupSpec(
                "mu_0.1cm",
                30,
                "unknown",
                {"unknown_obstacles.mu_per_m": 10.0, "min_start_source_distance_m": PAPER_MIN_START_SOURCE_M},
            ),
            GroupSpec(
                "mu_0.2cm",
                50,
                "unknown",
                {"unknown_obstacles.mu_per_m": 20.0, "min_start_source_distance_m": PAPER_MIN_START_SOURCE_M},
            ),
            GroupSpec(
                "mu_0.1-0.2cm",
                20,
                "unknown",
                {
                    "unknown_obstacles.mu_per_m": [10.0, 20.0],
                    "min_start_source_distance_m": PAPER_MIN_START_SOURCE_M,
                },
            ),
        ),
        "Paper protocol, fixed obstacles plus one unknown obstacle (section IV.2, Table 6): 30 cases with "
        "the unknown obstacle at mu = 0.1 cm^-1, 50 at 0.2 cm^-1, 20 uniform in 0.1-0.2 cm^-1.",
    ),
}


# ---------------------------------------------------------------------------------------------- the sites' protocols
#: SNR bands of the ``sites_snr`` set (``Case.snr``: the source's free-space rate at the start over the
#: background): low < 0.05 <= medium < 0.15 <= high. In the ``sites`` scenario about 27% / 43% / 30% of
#: the cases fall in each (2000 draws).
SNR_BANDS: dict[str, tuple[float, float]] = {
    "snr_low": (0.0, 0.05),
    "snr_medium": (0.05, 0.15),
    "snr_high": (0.15, math.inf),
}

#: The bright, cluttered sites (scenario ``sites``, docs/scenarios.md): name -> (seed, groups, description).
SITES_TESTSETS: dict[str, tuple[int, tuple[GroupSpec, ...], str]] = {
    "sites_obstacles": (
        20261215,
        tuple(
            GroupSpec(f"obst_{lo}-{hi}", 25, "sites", {"unknown_obstacles.count": [lo, hi]})
            for lo, hi in ((0, 1), (2, 3), (4, 5), (6, 7))
        ),
        "Bright, cluttered sites (scenario sites: 6,000-60,000 CPM at 1 m over 600-3,000 CPM, boxes half "
        "full blocks), by unknown-obstacle count: 25 cases each with 0-1, 2-3, 4-5 and 6-7 boxes.",
    ),
    "sites_snr": (
        20261216,
        (
            GroupSpec("snr_low", 34, "sites", snr=SNR_BANDS["snr_low"]),
            GroupSpec("snr_medium", 33, "sites", snr=SNR_BANDS["snr_medium"]),
            GroupSpec("snr_high", 33, "sites", snr=SNR_BANDS["snr_high"]),
        ),
        "Bright, cluttered sites (scenario sites, 0-7 boxes), by start SNR (source's free-space rate at the "
        "start over the background): low < 0.05 (34 cases), medium 0.05-0.15 (33), high >= 0.15 (33).",
    ),
}


# ---------------------------------------------------------------------------------------------- the world's protocols
def _world(label: str, n: int, **overrides: Any) -> GroupSpec:
    return GroupSpec(label, n, "world", overrides)


#: Slices of the ``world`` family (docs/scenarios.md, "Site families"): name -> (seed, groups, description).
#: Each keeps the family's clutter, physics and starts anywhere; only the site's shape is pinned.
WORLD_TESTSETS: dict[str, tuple[int, tuple[GroupSpec, ...], str]] = {
    "world_6m": (
        20261220,
        (_world("all", 100, side_m=6.0, aspect=1.0),),
        "Family world in a 6 m x 6 m arena: 100 cases, clutter, physics and starts as in the family.",
    ),
    "world_10m": (
        20261221,
        (_world("all", 100, side_m=10.0, aspect=1.0),),
        "Family world in a 10 m x 10 m arena: 100 cases.",
    ),
    "world_30m": (
        20261222,
        (_world("all", 100, side_m=30.0, aspect=1.0),),
        "Family world in a 30 m x 30 m arena: 100 cases (step limit 225).",
    ),
    "world_50m": (
        20261223,
        (_world("all", 100, side_m=50.0, aspect=1.0),),
        "Family world in a 50 m x 50 m arena: 100 cases (step limit 625).",
    ),
    "world_corridor": (
        20261224,
        (_world("all", 100, side_m=[20.0, 40.0], aspect=4.0),),
        "Family world in corridors of 1:4, 20 m x 5 m to 40 m x 10 m: 100 cases.",
    ),
    "world_rooms": (
        20261225,
        (
            _world(
                "all",
                100,
                side_m=[10.0, 30.0],
                aspect=[1.0, 2.0],
                **{"walls.count": [1, 2], "obstacles.2.count": [1, 2], "obstacles.3.count": [1, 2]},
            ),
        ),
        "Family world as rooms: 10-30 m, aspect up to 1:2, 1-2 interior walls with doorways and 2-4 thin "
        "plates (1-2 known, 1-2 unknown) besides the family's boxes: 100 cases.",
    ),
}


# ---------------------------------------------------------------------------------------------- several sources
def _sources(layout: str, k: int) -> GroupSpec:
    return GroupSpec(
        f"{k}_sources",
        25,
        layout,
        {
            "source.count": k,
            "source.intensity_cpm": [2000.0, 20000.0],
            "max_steps": 300,
            "min_start_source_distance_m": 1.0,
        },
    )


#: Cases of 0-3 sources in the paper's three layouts (docs/multisource.md): name -> (seed, groups, description).
MULTI_TESTSETS: dict[str, tuple[int, tuple[GroupSpec, ...], str]] = {
    f"multi_{layout}": (
        20261226 + i,
        tuple(_sources(layout, k) for k in range(4)),
        f"Several sources in the {layout} layout: 25 cases each of 0, 1, 2 and 3 sources, each 2,000-20,000 "
        "CPM at 1 m, at least 2 m from the others and 1 m from the start, the layout's background, 300 steps.",
    )
    for i, layout in enumerate(("free", "fixed", "unknown"))
}

#: Every shipped test set (``eval/testsets/<name>.json``), found by name by ``load_testset``.
SHIPPED_TESTSETS: dict[str, tuple[int, tuple[GroupSpec, ...], str]] = {
    **PAPER_TESTSETS,
    **SITES_TESTSETS,
    **WORLD_TESTSETS,
    **MULTI_TESTSETS,
}


def shipped_testset(name: str) -> TestSet:
    """Any shipped test set (the paper's or the sites'), generated afresh."""
    if name not in SHIPPED_TESTSETS:
        raise ConfigError(f"unknown shipped test set {name!r}; valid: {', '.join(SHIPPED_TESTSETS)}")
    seed, groups, description = SHIPPED_TESTSETS[name]
    return generate_testset(name, groups, seed, description=description)
