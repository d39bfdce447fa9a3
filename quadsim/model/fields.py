"""Field metadata for every record of the model — the vehicle, the simulation settings, the
disturbance, the gains, the trajectories: what a field means, in which unit, within which range,
from which choices. One helper, `declare`, declares it; the CLI's options (`--vehicle-param`,
`--config-param`, `--turbulence-param`, …), their help, the gains files' comments and the app's
widgets are generated from it.

    >>> from dataclasses import dataclass
    >>> from quadsim.model.fields import declare, declared, describe
    >>> @dataclass(frozen=True)
    ... class Rotor:
    ...     radius_m: float = declare(0.023, unit="m", doc="blade tip radius", lo=0.01, hi=0.1)
    >>> [describe(f) for f in declared(Rotor)]
    ['radius_m [m]: blade tip radius']

Kinds: 'float', 'integer', 'bool', 'vec3' (three numbers), 'vector' (a tuple of numbers),
'points' (a list of 3-points), 'choice' (one of `choices`), 'text', 'optional' (a float or None),
'record' (a nested record). A default of None means "not set" (the record then uses its own rule).
"""

from __future__ import annotations

import dataclasses

KINDS = ("float", "integer", "bool", "vec3", "vector", "points", "choice", "text", "optional", "record")


def _kind_of(default, choices) -> str:
    if isinstance(default, bool):
        return "bool"
    if isinstance(default, str):
        return "choice" if choices else "text"
    if isinstance(default, int):
        return "integer"
    if isinstance(default, (list, tuple)):
        return "vector"
    return "float"


def declare(default, *, doc: str = "", unit: str = "", kind: str | None = None, choices: tuple = (),
            lo: float | None = None, hi: float | None = None, scale: str = "lin", labels: tuple = (),
            label: str = "", note: str = "", check: str = "finite", group: str = ""):
    """A record field with its metadata (the module docstring has an example).

    Parameters
    ----------
    default : the field's default (a list becomes a tuple).
    doc : what the field is, one line (help texts, tooltips).
    unit : SI unit ("" for none), shown in brackets.
    kind : one of KINDS; None: from the default (bool, choice/text, integer, vector, float).
    choices : the allowed words of a 'choice' field.
    lo, hi : the widget's soft range (a value beyond it is valid where the record's check allows).
    scale : 'lin' or 'log' (a weight typed as a number, with a log₁₀ slider).
    labels : the entries' names of a vector field ("x", "y", "z").
    label : a short display name (default: the field's name).
    note : the comment a gains file writes after the entry.
    check : what a trajectory's float must be ('finite', 'positive', 'nonnegative').
    group : the group a gain belongs to, e.g. a cascade's loop (the app shows a group's fields in
        one folder with this title, each slider labelled with the field's whole name).

    Returns
    -------
    dataclasses.Field
        The field, its metadata in `.metadata`.

    Examples
    --------
    >>> f = declare((0.0, 0.0, 1.0), unit="m", kind="vec3", doc="hover point")
    >>> f.default, f.metadata["kind"], f.metadata["optional"]
    ((0.0, 0.0, 1.0), 'vec3', False)
    """
    kind = kind or _kind_of(default, choices)
    if kind not in KINDS:
        raise ValueError(f"declare: unknown kind {kind!r}; choose from {', '.join(KINDS)}")
    meta = {"doc": doc, "unit": unit, "kind": kind, "choices": tuple(choices), "optional": default is None,
            "lo": lo, "hi": hi, "scale": scale, "labels": tuple(labels), "label": label, "note": note,
            "check": check, "group": group}
    if isinstance(default, list):
        default = tuple(default)
    return dataclasses.field(default=default, metadata=meta)


def declared(cls_or_obj) -> list[dataclasses.Field]:
    """The fields of a record declared with `declare`, in order."""
    return [f for f in dataclasses.fields(cls_or_obj) if "doc" in f.metadata]


def describe(f: dataclasses.Field) -> str:
    """One line for help texts: name [unit] (X,Y,Z | one of …): doc.

    Parameters
    ----------
    f : dataclasses.Field
        A field declared with `declare`.

    Returns
    -------
    str
        The line.

    Examples
    --------
    >>> from quadsim import Turbulence, Vehicle
    >>> print(describe(next(f for f in declared(Vehicle) if f.name == "inertia_kgm2")))
    inertia_kgm2 [kg·m²] (X,Y,Z): principal inertia (Ixx, Iyy, Izz) about the body axes
    >>> print(describe(declared(Turbulence)[0]))
    severity (light|moderate|severe): MIL-F-8785C light / moderate / severe: sets W20
    """
    m = f.metadata
    unit = f" [{m['unit']}]" if m["unit"] else ""
    shape = {"vec3": " (X,Y,Z)", "choice": f" ({'|'.join(m['choices'])})", "bool": " (true|false)"}.get(m["kind"], "")
    doc = f": {m['doc']}" if m["doc"] else ""
    return f"{f.name}{unit}{shape}{doc}"


def parse_value(f: dataclasses.Field, value):
    """A value given for a field, checked for its shape (the record checks its range).

    Parameters
    ----------
    f : dataclasses.Field
        A field declared with `declare`.
    value : float, tuple, str or bool
        A number, a 3-tuple, a word, true/false, or 'none' for an optional field.

    Returns
    -------
    The value as the field holds it (float, int, tuple, str, bool or None).

    Raises
    ------
    ValueError
        Naming the field, if the value has the wrong shape.

    Examples
    --------
    >>> from quadsim import Vehicle
    >>> lag = next(f for f in declared(Vehicle) if f.name == "motor_lag_per_s")
    >>> parse_value(lag, 50), parse_value(lag, "none")
    (50.0, None)
    >>> parse_value(lag, "fast")
    Traceback (most recent call last):
    ...
    ValueError: motor_lag_per_s: expected a number, got 'fast'
    """
    m = f.metadata
    if m["optional"] and isinstance(value, str) and value.lower() == "none":
        return None
    if m["kind"] == "choice":
        if value not in m["choices"]:
            raise ValueError(f"{f.name}: expected one of {', '.join(m['choices'])}, got {value!r}")
        return value
    if m["kind"] == "bool":
        if isinstance(value, bool):
            return value
        if isinstance(value, float | int) and value in (0, 1):
            return bool(value)
        if isinstance(value, str) and value.lower() in ("true", "false"):
            return value.lower() == "true"
        raise ValueError(f"{f.name}: expected true or false, got {value!r}")
    if m["kind"] == "vec3":
        if not (isinstance(value, tuple) and len(value) == 3):
            raise ValueError(f"{f.name}: expected X,Y,Z (three numbers), got {value!r}")
        return value
    if m["kind"] == "vector":
        if not (isinstance(value, tuple) and value and all(isinstance(x, float | int) for x in value)):
            raise ValueError(f"{f.name}: expected numbers separated by commas, got {value!r}")
        return value
    if m["kind"] == "points":
        if not (isinstance(value, tuple) and value and all(isinstance(r, tuple) for r in value)):
            raise ValueError(f"{f.name}: expected rows of numbers (A,B;C,D), got {value!r}")
        return value
    if not isinstance(value, float | int) or isinstance(value, bool):
        raise ValueError(f"{f.name}: expected a number, got {value!r}")
    return int(value) if m["kind"] == "integer" and float(value).is_integer() else float(value)


def fields_dict(rec) -> dict:
    """Every constructor field of a record, tuples as lists (JSON-ready)."""
    return {f.name: listed(getattr(rec, f.name)) for f in dataclasses.fields(rec) if f.init}


def listed(val):
    """Tuples (nested too) as lists."""
    return [listed(x) for x in val] if isinstance(val, tuple) else val
