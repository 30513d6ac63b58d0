"""YAML in and out, kept apart so that the JSON-only paths (the deploy package) run without PyYAML.

- ``Loader``: libyaml's safe loader where there is one (about 20x faster), refusing duplicate keys and
  reading ``1e-3`` as a float (YAML 1.2), not a string.
- ``parse_bounded``: ``MAX_DEPTH`` and ``MAX_NODES`` counted on the event stream, and the parse stops at
  the first excess, before any node is built; aliases are then counted expanded on the node graph
  (shared nodes there, so that check is linear in the file too).
- ``dump``: block-style YAML, keys in order.
"""

from __future__ import annotations

import re
from typing import Any

from saccl.errors import ConfigError
from saccl.safeio import MAX_DEPTH, MAX_NODES, short

try:
    import yaml
except ImportError:  # pragma: no cover - the light deploy install (numpy, pydantic and onnxruntime only)
    raise ConfigError(
        "reading or writing YAML needs PyYAML (pip install pyyaml), or use a .json file"
    ) from None

__all__ = ["Loader", "YAMLError", "dump", "parse_bounded"]

YAMLError = yaml.YAMLError


_FLOAT_RE = re.compile(
    r"""^(?:[-+]?(?:[0-9][0-9_]*)\.[0-9_]*(?:[eE][-+]?[0-9]+)?
        |[-+]?(?:[0-9][0-9_]*)(?:[eE][-+]?[0-9]+)
        |\.[0-9_]+(?:[eE][-+]?[0-9]+)?
        |[-+]?\.(?:inf|Inf|INF)
        |\.(?:nan|NaN|NAN))$""",
    re.X,
)


class Loader(
    getattr(yaml, "CSafeLoader", yaml.SafeLoader)
):  # libyaml's parser where there is one: ~20x faster
    """SafeLoader that rejects duplicate keys and reads ``1e-3`` as a float (YAML 1.2), not a string."""

    def construct_mapping(self, node: yaml.MappingNode, deep: bool = False) -> dict:
        seen: dict[Any, Any] = {}
        for key_node, _ in node.value:
            key = self.construct_object(key_node, deep=True)
            if key in seen:
                raise yaml.constructor.ConstructorError(
                    "while constructing a mapping",
                    node.start_mark,
                    f"duplicate key {key!r}",
                    key_node.start_mark,
                )
            seen[key] = True
        return super().construct_mapping(node, deep=deep)


Loader.yaml_implicit_resolvers = {k: list(v) for k, v in yaml.SafeLoader.yaml_implicit_resolvers.items()}
for _ch in "-+0123456789.":
    Loader.yaml_implicit_resolvers[_ch] = [
        (tag, rx)
        for tag, rx in Loader.yaml_implicit_resolvers.get(_ch, [])
        if tag != "tag:yaml.org,2002:float"
    ]
Loader.add_implicit_resolver("tag:yaml.org,2002:float", _FLOAT_RE, list("-+0123456789."))


def parse_bounded(text: str, source: str = "", loader: type | None = None) -> Any:
    """``yaml.load(text, loader)`` within ``MAX_DEPTH`` and ``MAX_NODES``: both are counted on the event
    stream and the parse stops at the first excess, before any node is built; aliases are then counted
    expanded on the node graph (shared nodes there, so that check is linear in the file too)."""
    loader = loader or Loader
    depth = nodes = 0
    try:
        for event in yaml.parse(text, Loader=loader):
            if isinstance(event, (yaml.MappingStartEvent, yaml.SequenceStartEvent)):
                depth += 1
                if depth > MAX_DEPTH:
                    raise ConfigError(f"nested deeper than {MAX_DEPTH} levels", source=source)
            elif isinstance(event, (yaml.MappingEndEvent, yaml.SequenceEndEvent)):
                depth -= 1
                continue
            elif not isinstance(event, (yaml.ScalarEvent, yaml.AliasEvent)):
                continue
            nodes += 1
            if nodes > MAX_NODES:
                raise ConfigError(f"more than {MAX_NODES} values", source=source)
        load = loader(text)
        try:
            node = load.get_single_node()
            if node is None:
                return None
            _check_expanded_size(node, source)
            return load.construct_document(node)
        finally:
            load.dispose()
    except yaml.YAMLError as err:
        raise _yaml_error(err, source) from None


def _yaml_error(err: yaml.YAMLError, source: str) -> ConfigError:
    if isinstance(err, yaml.MarkedYAMLError):
        mark = err.problem_mark or err.context_mark
        where = f"line {mark.line + 1}, column {mark.column + 1}: " if mark is not None else ""
        problem = "; ".join(p for p in (err.problem, err.context) if p)  # what is wrong first: a tab, say
        return ConfigError(f"{where}invalid YAML: {problem[:200]}", source=source)
    return ConfigError(f"invalid YAML: {short(str(err), 200)}", source=source)


def _check_expanded_size(root: yaml.Node, source: str) -> None:
    sizes: dict[int, int] = {}
    order: list[yaml.Node] = []
    stack = [root]
    while stack:  # iterative post-order, memoised by node identity (aliases = shared nodes)
        node = stack.pop()
        if id(node) in sizes:
            continue
        sizes[id(node)] = -1
        order.append(node)
        if isinstance(node, yaml.MappingNode):
            stack.extend(x for kv in node.value for x in kv)
        elif isinstance(node, yaml.SequenceNode):
            stack.extend(node.value)
    for node in reversed(order):
        if isinstance(node, yaml.MappingNode):
            total = 1 + sum(sizes[id(k)] + sizes[id(v)] for k, v in node.value)
        elif isinstance(node, yaml.SequenceNode):
            total = 1 + sum(sizes[id(v)] for v in node.value)
        else:
            total = 1
        if total > MAX_NODES:
            raise ConfigError(
                f"the document expands (through YAML aliases) to more than {MAX_NODES} values", source=source
            )
        sizes[id(node)] = total


def dump(data: Any) -> str:
    """``data`` (plain) as YAML text: block style with flow leaves, keys in order, Unicode kept."""
    return yaml.safe_dump(data, sort_keys=False, default_flow_style=None, allow_unicode=True)
