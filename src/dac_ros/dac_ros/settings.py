"""Settings, defined once: a dataclass field carries its default, its help text and a check.

Node parameters (:mod:`dac_ros.ros_params`), command-line flags and the README's tables are
derived from these fields, so each setting is written down in one place. Plain Python: the
teleop nodes, the recorder and the DAC core all build on it without importing torch or rclpy.
"""
from __future__ import annotations

import dataclasses
from dataclasses import field
from typing import Any, Callable

Check = Callable[[Any], "str | None"]


def documented(default: Any, help: str, check: Check | None = None) -> Any:  # noqa: A002 - "help" mirrors argparse
    """A dataclass field with its help text and, optionally, a check: a function of the value
    that returns ``None`` when it is valid, else what is wrong (e.g. ``"must be > 0"``)."""
    metadata = {"help": help, "check": check}
    if isinstance(default, (list, dict, tuple)):
        return field(default_factory=lambda: type(default)(default), metadata=metadata)
    return field(default=default, metadata=metadata)


# ---------------------------------------------------------------- checks
def positive(value: Any) -> str | None:
    return None if value > 0 else "must be > 0"


def non_negative(value: Any) -> str | None:
    return None if value >= 0 else "must be >= 0"


def unit_interval(value: Any) -> str | None:
    return None if 0 <= value <= 1 else "must be in [0, 1]"


def non_empty(value: Any) -> str | None:
    return None if len(value) > 0 else "must not be empty"


def one_of(*choices: Any) -> Check:
    def check(value: Any) -> str | None:
        return None if value in choices else f"must be one of {', '.join(map(str, choices))}"
    return check


def all_positive(value: Any) -> str | None:
    return None if len(value) > 0 and all(v > 0 for v in value) else "must be a non-empty list of values > 0"


def problems(config: Any, prefix: str = "") -> list[str]:
    """Every field of the (nested) dataclass instance ``config`` whose check fails, as
    ``"<prefix><field> = <value>: <what is wrong>"``."""
    out: list[str] = []
    for f in dataclasses.fields(config):
        value = getattr(config, f.name)
        if dataclasses.is_dataclass(value):
            out += problems(value, f"{prefix}{f.name}.")
            continue
        check = f.metadata.get("check")
        problem = check(value) if check is not None else None
        if problem:
            out.append(f"{prefix}{f.name} = {value!r}: {problem}")
    return out


def tuple_fields(d: dict[str, Any]) -> dict[str, Any]:
    """A dataclass's fields read back from JSON: lists (JSON has no tuples) become tuples."""
    return {k: tuple(v) if isinstance(v, list) else v for k, v in d.items()}
