"""Field metadata for the model's records: what a field means, in which unit, within which range,
from which choices. The CLI's options and the help texts are generated from it (see
`quadsim.model.disturbance.Turbulence`, whose every field `quadsim run --turbulence-param` sets)."""

from __future__ import annotations

import dataclasses


def spec(default, *, doc: str, unit: str = "", kind: str = "number", choices: tuple = ()):
    """A record field with its metadata. kind: 'number', 'integer', 'vec3' (three numbers), 'word'
    (one of `choices`), 'record' (a nested record); a default of None means "not set" (the record
    then uses its own rule, or has none of it)."""
    meta = {"doc": doc, "unit": unit, "kind": kind, "choices": tuple(choices), "optional": default is None}
    return dataclasses.field(default=default, metadata=meta)


def specs(cls_or_obj) -> list[dataclasses.Field]:
    """The fields of a record declared with `spec`, in order."""
    return [f for f in dataclasses.fields(cls_or_obj) if "doc" in f.metadata]


def describe(f: dataclasses.Field) -> str:
    """One line for help texts: name [unit] (X,Y,Z | one of …): doc."""
    m = f.metadata
    unit = f" [{m['unit']}]" if m["unit"] else ""
    shape = {"vec3": " (X,Y,Z)", "word": f" ({'|'.join(m['choices'])})"}.get(m["kind"], "")
    return f"{f.name}{unit}{shape}: {m['doc']}"


def parse_value(f: dataclasses.Field, value):
    """A value given for field f (a number, a 3-tuple, a word, or 'none' for an optional field),
    checked for its shape; ValueError naming the field. The record checks its range."""
    m = f.metadata
    if m["optional"] and isinstance(value, str) and value.lower() == "none":
        return None
    if m["kind"] == "word":
        if value not in m["choices"]:
            raise ValueError(f"{f.name}: expected one of {', '.join(m['choices'])}, got {value!r}")
        return value
    if m["kind"] == "vec3":
        if not (isinstance(value, tuple) and len(value) == 3):
            raise ValueError(f"{f.name}: expected X,Y,Z (three numbers), got {value!r}")
        return value
    if not isinstance(value, float | int) or isinstance(value, bool):
        raise ValueError(f"{f.name}: expected a number, got {value!r}")
    return float(value)
