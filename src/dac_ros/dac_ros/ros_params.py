"""Declaring a node's ROS parameters from one table, so code and docs cannot drift.

Each node lists its parameters as :class:`Param` rows; :func:`declare_all`
declares them with their descriptions (``ros2 param describe`` shows them) and
returns the values, and :func:`markdown_table` renders the same rows for the
README.
"""
from __future__ import annotations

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
