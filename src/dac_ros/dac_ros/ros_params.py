"""Declaring a node's ROS parameters from one table, so code and docs cannot drift.

Each node lists its parameters as :class:`Param` rows; :func:`declare_all`
declares them with their descriptions (``ros2 param describe`` shows them) and
returns the values, and :func:`markdown_table` renders the same rows for the
README.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any, Sequence


@dataclass(frozen=True)
class Param:
    """One ROS parameter: its name, default (which fixes its type) and what it means."""

    name: str
    default: Any
    description: str


def declare_all(node, params: Sequence[Param]) -> dict[str, Any]:
    """Declare every parameter on ``node``; returns ``{name: value}`` (YAML/CLI overrides applied)."""
    from rcl_interfaces.msg import ParameterDescriptor

    values = {}
    for param in params:
        descriptor = ParameterDescriptor(description=param.description)
        values[param.name] = node.declare_parameter(param.name, param.default, descriptor).value
    return values


def markdown_table(params: Sequence[Param]) -> str:
    """The parameters as a Markdown table (name, default, description)."""
    rows = ["| parameter | default | description |", "|---|---|---|"]
    for p in params:
        default = f"`{p.default!r}`" if not isinstance(p.default, str) else f"`\"{p.default}\"`"
        rows.append(f"| `{p.name}` | {default} | {p.description} |")
    return "\n".join(rows)


def dataclass_params(prefix: str, config: Any, skip: Sequence[str] = ()) -> list[Param]:
    """One :class:`Param` per field of the (nested) dataclass instance ``config``, named
    ``prefix.field`` (``prefix.sub.field`` for nested ones), its value the default and its
    ``help`` metadata the description. Tuples become lists (ROS arrays). ``skip``: dotted
    field names (without the prefix) to leave out."""
    out: list[Param] = []
    for f in dataclasses.fields(config):
        value = getattr(config, f.name)
        if f.name in skip:
            continue
        if dataclasses.is_dataclass(value):
            inner = [s[len(f.name) + 1:] for s in skip if s.startswith(f.name + ".")]
            out += dataclass_params(f"{prefix}.{f.name}", value, inner)
            continue
        default = list(value) if isinstance(value, tuple) else value
        out.append(Param(f"{prefix}.{f.name}", default, f.metadata.get("help", "")))
    return out


def dataclass_from_params(config: Any, prefix: str, values: dict[str, Any]) -> Any:
    """A copy of dataclass instance ``config`` with every ``prefix.field`` found in ``values``
    (as :func:`declare_all` returns them) applied; lists become tuples again."""
    changes: dict[str, Any] = {}
    for f in dataclasses.fields(config):
        name = f"{prefix}.{f.name}"
        current = getattr(config, f.name)
        if dataclasses.is_dataclass(current):
            changes[f.name] = dataclass_from_params(current, name, values)
        elif name in values:
            value = values[name]
            changes[f.name] = tuple(value) if isinstance(current, tuple) else type(current)(value)
    return dataclasses.replace(config, **changes)
