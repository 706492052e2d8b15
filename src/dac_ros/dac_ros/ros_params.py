"""Declaring a node's ROS parameters from one table, so code and docs cannot drift.

Each node lists its parameters as :class:`Param` rows, most of them derived from a
settings dataclass with :func:`dataclass_params` (its fields' defaults, ``help``
texts and checks); :func:`declare_all` declares them with their descriptions
(``ros2 param describe`` shows them), read-only (no node applies a change after
start-up, so ``ros2 param set`` is refused instead of answering "successful" and
doing nothing), checks every value and returns them; :func:`markdown_table`
renders the same rows for the README.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any, Callable, Sequence


class ParameterError(ValueError):
    """A parameter value that the node cannot run with; the message names the parameter."""


@dataclass(frozen=True)
class Param:
    """One ROS parameter: its name, default (which fixes its type), what it means, and an
    optional check (``value -> None`` if valid, else what is wrong)."""

    name: str
    default: Any
    description: str
    check: Callable[[Any], str | None] | None = None


def declare_all(node, params: Sequence[Param]) -> dict[str, Any]:
    """Declare every parameter on ``node`` (read-only); returns ``{name: value}`` with YAML/CLI
    overrides applied. Raises :class:`ParameterError` naming the first bad value."""
    from rcl_interfaces.msg import ParameterDescriptor
    from rclpy.exceptions import InvalidParameterTypeException

    values = {}
    for param in params:
        is_float = isinstance(param.default, float)
        # Floats accept integers too (a YAML "control_rate: 20" is an integer).
        descriptor = ParameterDescriptor(description=param.description, read_only=True, dynamic_typing=is_float)
        try:
            value = node.declare_parameter(param.name, param.default, descriptor).value
        except InvalidParameterTypeException as error:
            raise ParameterError(f"parameter {param.name}: {error}") from None
        values[param.name] = checked(param, value)
    return values


def checked(param: Param, value: Any) -> Any:
    """``value`` for ``param``, of its default's type (integers accepted for floats); raises
    :class:`ParameterError` naming the parameter when the type or its check says no."""
    if isinstance(param.default, float):
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ParameterError(f"parameter {param.name} must be a number, not {value!r}")
        value = float(value)
    elif param.default is not None and type(value) is not type(param.default) and not (
            isinstance(param.default, list) and isinstance(value, (list, tuple))):
        raise ParameterError(f"parameter {param.name} must be of type {type(param.default).__name__}, "
                             f"not {value!r}")
    if isinstance(value, list) and param.default and isinstance(param.default[0], float):
        value = [float(v) for v in value]
    problem = param.check(value) if param.check is not None else None
    if problem:
        raise ParameterError(f"parameter {param.name} = {value!r}: {problem}")
    return value


def markdown_table(params: Sequence[Param], first: str = "parameter") -> str:
    """The parameters as a Markdown table (name, default, description; ``first``: the name column's title)."""
    rows = [f"| {first} | default | description |", "|---|---|---|"]
    for p in params:
        default = f"`{p.default!r}`" if not isinstance(p.default, str) else f"`\"{p.default}\"`"
        rows.append(f"| `{p.name}` | {default} | {p.description} |")
    return "\n".join(rows)


def _join(prefix: str, name: str) -> str:
    return f"{prefix}.{name}" if prefix else name


def dataclass_params(prefix: str, config: Any, skip: Sequence[str] = ()) -> list[Param]:
    """One :class:`Param` per field of the (nested) dataclass instance ``config``, named
    ``prefix.field`` (``prefix.sub.field`` for nested ones; just ``field`` when ``prefix`` is
    empty), its value the default, its ``help`` metadata the description and its ``check``
    metadata the check. Tuples become lists (ROS arrays). ``skip``: dotted field names
    (without the prefix) to leave out."""
    out: list[Param] = []
    for f in dataclasses.fields(config):
        value = getattr(config, f.name)
        if f.name in skip:
            continue
        if dataclasses.is_dataclass(value):
            inner = [s[len(f.name) + 1:] for s in skip if s.startswith(f.name + ".")]
            out += dataclass_params(_join(prefix, f.name), value, inner)
            continue
        default = list(value) if isinstance(value, tuple) else value
        out.append(Param(_join(prefix, f.name), default, f.metadata.get("help", ""), f.metadata.get("check")))
    return out


def dataclass_from_params(config: Any, prefix: str, values: dict[str, Any]) -> Any:
    """A copy of dataclass instance ``config`` with every ``prefix.field`` found in ``values``
    (as :func:`declare_all` returns them) applied; lists become tuples again."""
    changes: dict[str, Any] = {}
    for f in dataclasses.fields(config):
        name = _join(prefix, f.name)
        current = getattr(config, f.name)
        if dataclasses.is_dataclass(current):
            changes[f.name] = dataclass_from_params(current, name, values)
        elif name in values:
            value = values[name]
            changes[f.name] = tuple(value) if isinstance(current, tuple) else type(current)(value)
    return dataclasses.replace(config, **changes)
