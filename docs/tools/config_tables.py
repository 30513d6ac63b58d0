#!/usr/bin/env python
"""The field tables of docs/training.md, "Configuration reference", made from ``TrainConfig`` itself.

    python docs/tools/config_tables.py           # rewrite the tables in docs/training.md
    python docs/tools/config_tables.py --check   # exit 1 if they differ from the fields (tests run this)

Each table lists a section's fields with their default and the field's docstring, so the page cannot drift
from the code: ``tests/test_training.py`` fails when a field is added, removed, re-defaulted or re-described
without the page being regenerated.
"""

from __future__ import annotations

import argparse
import dataclasses
import re
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))
PAGE = ROOT / "docs" / "training.md"
SECTIONS = ("agent", "sac", "replay", "curriculum", "eval", "collector", "log", "checkpoint")
_DEFAULT_SUMMARIES = {"curriculum.regions": "4 y-bands"}  # a long default, summarised


def _default(f: dataclasses.Field) -> object:
    if f.default is not dataclasses.MISSING:
        return f.default
    return f.default_factory()  # type: ignore[misc]


def table(cls: type, prefix: str) -> str:
    from saccl.config import field_docs

    docs = field_docs(cls)
    rows = ["| field | default | meaning |", "|---|---|---|"]
    for f in dataclasses.fields(cls):
        if dataclasses.is_dataclass(_default(f)):
            continue  # a nested section: its own table
        name = f"{prefix}{f.name}"
        value = _default(f)
        default = _DEFAULT_SUMMARIES.get(name, repr(str(value) if isinstance(value, Path) else value))
        meaning = docs.get(f.name, "").replace("|", "\\|")  # a pipe would end the cell
        rows.append(f"| `{name}` | `{default}` | {meaning} |")
    return "\n".join(rows)


def tables() -> dict[str, str]:
    """``{heading: table}`` for the page's ``#### `top level` ``, ``#### `agent.` `` ... headings."""
    from saccl.training.config import TrainConfig

    defaults = TrainConfig()
    out = {"top level": table(TrainConfig, "")}
    for name in SECTIONS:
        out[f"{name}."] = table(type(getattr(defaults, name)), f"{name}.")
    return out


def render(page: str) -> str:
    """``page`` with every table under a generated heading replaced."""
    for heading, body in tables().items():
        pattern = re.compile(rf"(#### `{re.escape(heading)}`\n\n)(\|.*?\n)(?=\n|\Z)", re.S)
        page, n = pattern.subn(lambda m, body=body: m.group(1) + body + "\n", page)
        if n != 1:
            raise SystemExit(f"error: {PAGE}: expected one table under #### `{heading}`, found {n}")
    return page


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--check", action="store_true", help="exit 1 if the page differs from the fields")
    args = p.parse_args()
    old = PAGE.read_text()
    new = render(old)
    if args.check:
        if new != old:
            print(f"{PAGE} is out of date: python docs/tools/config_tables.py", file=sys.stderr)
            return 1
        return 0
    PAGE.write_text(new)
    return 0


if __name__ == "__main__":
    sys.exit(main())
