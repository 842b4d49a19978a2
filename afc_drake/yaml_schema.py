"""The typed-YAML check shared by the scenario and the robot description: every key known, every
value of its field's type, with an error that names the full key (``plant.friction.<joint>.coulomb_nm``).

Drake's ``yaml_load_typed`` rejects the same documents, but its messages do not say where.
"""

import math
import typing
from dataclasses import fields, is_dataclass


class SchemaError(ValueError):
    """A document that does not fit its schema; the message names the key."""


def check_schema(data, schema, key: str = "", *, error=SchemaError) -> None:
    """Raises ``error`` (a ValueError type) naming the full key of the first unknown key or mistyped value.

    ``yaml_load_typed`` rejects the same documents, but its messages do not say where
    ("could not convert string to float: 'abc'"); this walk does, before it runs.
    """
    where = key or "scenario"
    origin = typing.get_origin(schema)
    if origin is typing.Union:  # Optional[X]
        if data is None:
            return
        (schema,) = [a for a in typing.get_args(schema) if a is not type(None)]
        return check_schema(data, schema, key, error=error)
    if is_dataclass(schema):
        if not isinstance(data, dict):
            raise error(f"{where}: expected a mapping of {schema.__name__} fields, got {data!r}")
        hints = typing.get_type_hints(schema)
        for name, value in data.items():
            if name not in hints:
                known = ", ".join(f.name for f in fields(schema))
                raise error(f"{key + '.' if key else ''}{name}: unknown key (known: {known})")
            check_schema(value, hints[name], f"{key + '.' if key else ''}{name}", error=error)
    elif origin is dict:
        if not isinstance(data, dict):
            raise error(f"{where}: expected a mapping, got {data!r}")
        _, value_type = typing.get_args(schema)
        for name, value in data.items():
            check_schema(value, value_type, f"{where}.{name}", error=error)
    elif origin is list:
        if not isinstance(data, list):
            raise error(f"{where}: expected a list, got {data!r}")
        (item_type,) = typing.get_args(schema)
        for i, value in enumerate(data):
            check_schema(value, item_type, f"{where}[{i}]", error=error)
    elif schema is float:
        if isinstance(data, bool) or not isinstance(data, (int, float)) and not _yaml12_float(data):
            raise error(f"{where}: expected a number, got {data!r}")
    elif schema is int:
        if isinstance(data, bool) or not isinstance(data, int):
            raise error(f"{where}: expected an integer, got {data!r}")
    elif schema is bool:
        if not isinstance(data, bool):
            raise error(f"{where}: expected true or false, got {data!r}")
    elif schema is str:
        if not isinstance(data, str):
            raise error(f"{where}: expected a string, got {data!r}")


def _yaml12_float(data) -> bool:
    """A string PyYAML (YAML 1.1) leaves unparsed that Drake's YAML reader takes as a number:
    ``1.0e4``, ``1e-3`` (YAML 1.1 wants ``1.0e+4``)."""
    if not isinstance(data, str):
        return False
    try:
        float(data)
    except ValueError:
        return False
    return data.strip().lower() not in ("nan", "inf", "-inf", "+inf", "infinity", "-infinity")




def first_non_finite(obj, prefix: str = ""):
    """``(key, value)`` of the first non-finite float in the dataclass tree ``obj``, also inside
    lists and mappings (``plant.pushes[0].impulse_ns[1]``, ``drives.<joint>.friction.coulomb_nm``);
    None when every float is finite."""
    if is_dataclass(obj):
        items = [(getattr(obj, f.name), f"{prefix}.{f.name}" if prefix else f.name) for f in fields(obj)]
    elif isinstance(obj, float):
        return None if math.isfinite(obj) else (prefix, obj)
    elif isinstance(obj, (list, tuple)):
        items = [(item, f"{prefix}[{i}]") for i, item in enumerate(obj)]
    elif isinstance(obj, dict):
        items = [(item, f"{prefix}.{name}") for name, item in obj.items()]
    else:
        return None
    return next((bad for bad in (first_non_finite(item, key) for item, key in items) if bad), None)


def check_numbers(config, where: str, *, positive=(), non_negative=(), finite=()) -> None:
    """Raises ValueError ``<where>.<field> must be ...`` for the first field of ``config`` that is
    not finite (every field named), then not > 0 (``positive``), then not >= 0 (``non_negative``).
    ``finite``: fields with no sign of their own (bounds checked against each other by the caller)."""
    for name in (*positive, *non_negative, *finite):
        value = getattr(config, name)
        if not math.isfinite(value):
            raise ValueError(f"{where}.{name} must be finite, got {value}")
    for name in positive:
        if not getattr(config, name) > 0:
            raise ValueError(f"{where}.{name} must be > 0, got {getattr(config, name)}")
    for name in non_negative:
        if not getattr(config, name) >= 0:
            raise ValueError(f"{where}.{name} must be >= 0, got {getattr(config, name)}")
