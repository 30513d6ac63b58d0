"""The ``field:`` section of a scenario: which field model the detector reads (docs/survey.md).

Kept apart from ``saccl.task.scenario`` so that the scenario module only gains one optional field; the
models themselves are built in ``saccl.task.fields``.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

from saccl.config import ConfigError, convert


@dataclass(frozen=True)
class FieldSpec:
    """Which field model the detector reads. The default (no ``field:`` section) is ``analytic``."""

    model: Literal["analytic", "fitted", "measured"] = "analytic"
    """``analytic``: the case's source and background (the built-ins); ``fitted``: the same physics with
    K / (4 pi) and H_b fitted to ``survey`` by Poisson maximum likelihood; ``measured``: a map
    interpolated from the survey's readings (exact at them, > 0 everywhere)."""
    survey: str | None = None
    """The survey CSV (``saccl-survey v1``, docs/survey.md); needed by ``fitted`` and ``measured``. A
    relative path is looked up beside the scenario file, then in the working directory, then in the
    shipped scenes (``assets/scenes/``)."""
    exclude_within_m: float = 1.0
    """Readings closer than this to the source are left out of the fit, m (the paper's 1 m: its cased
    source read low there). The measured map still honours them."""

    base_dir: str | None = dataclasses.field(default=None, init=False, compare=False, repr=False)
    """Folder of the scenario file the spec came from (set by the loader; not written back)."""

    def __post_init__(self) -> None:
        object.__setattr__(
            self, "model", convert(Literal["analytic", "fitted", "measured"], self.model, "model")
        )
        object.__setattr__(self, "survey", convert(str | None, self.survey, "survey"))
        object.__setattr__(
            self, "exclude_within_m", convert(float, self.exclude_within_m, "exclude_within_m")
        )
        if not (math.isfinite(self.exclude_within_m) and self.exclude_within_m >= 0):
            raise ConfigError(f"must be >= 0 m and finite, got {self.exclude_within_m!r}", "exclude_within_m")
        if self.model == "analytic" and self.survey is not None:
            raise ConfigError("the analytic model reads no survey; choose 'fitted' or 'measured'", "survey")
        if self.model != "analytic" and not (self.survey or "").strip():
            raise ConfigError(f"the {self.model} model needs a survey file", "survey")

    def with_base_dir(self, folder: str | Path) -> FieldSpec:
        """The same spec, resolving a relative ``survey`` beside ``folder`` first."""
        out = dataclasses.replace(self)
        object.__setattr__(out, "base_dir", str(folder))
        return out

    def survey_path(self) -> Path:
        """The survey file this spec names (see ``survey``); raises ``ConfigError`` if it is not found."""
        from saccl import paths

        if self.survey is None:
            raise ConfigError(f"the {self.model} model needs a survey file", "field.survey")
        given = Path(self.survey)
        candidates = [given] if given.is_absolute() else []
        if not given.is_absolute():
            if self.base_dir:
                candidates.append(Path(self.base_dir) / given)
            candidates.append(Path.cwd() / given)
            candidates.append(paths.scenes_dir() / given)
        for c in candidates:
            if c.is_file():
                return c
        raise ConfigError(
            f"survey file {self.survey!r} not found (looked in: {', '.join(str(c.parent) for c in candidates)})",
            "field.survey",
        )
