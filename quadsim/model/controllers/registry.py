"""The controller registry: one entry per control law, read by every layer above the kernel (the
Scenario's type check, scenario and gains files, the CLI's choices, the app's widgets).

A controller is a frozen gains dataclass whose fields carry their metadata (`gain`: unit, the
widget's range, scale, axis labels) plus a `ControllerSpec` registered with `register`. The
compiled law is dispatched by the gains record's `ctrl_id` in `controllers.base`.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

from quadsim.model._validate import declared_fields


def gain(default, *, unit: str, lo: float = 0.0, hi: float = 1.0, scale: str = "lin", labels: tuple = (),
         help: str = "", choices: tuple = ()):
    """A gains field with its metadata: unit, the widget's range [lo, hi] (soft: a wider value is
    valid where the record's check allows, and widens the widget), scale 'lin' or 'log' (a weight
    typed as a number, with a log₁₀ slider), labels of the vector's entries, choices of a text
    field (a dropdown); a bool is a checkbox."""
    meta = {"unit": unit, "lo": lo, "hi": hi, "scale": scale, "labels": tuple(labels), "help": help,
            "choices": tuple(choices)}
    if isinstance(default, (list, tuple)):
        return field(default=tuple(default), metadata=meta)
    return field(default=default, metadata=meta)


def gain_fields(cls_or_obj) -> list[dataclasses.Field]:
    """The gains fields of a record (declared with `gain`), in order."""
    return declared_fields(cls_or_obj)


def with_entries(gains, entries, values):
    """A copy of the gains record with vector entries set: entries [(field, index)], values the
    same length (each record checks its new values)."""
    vals: dict[str, list] = {}
    for (name, idx), x in zip(entries, values, strict=True):
        vals.setdefault(name, list(getattr(gains, name)))[idx] = float(x)
    return dataclasses.replace(gains, **{k: tuple(v) for k, v in vals.items()})


@dataclass(frozen=True)
class ControllerSpec:
    """A registered controller: name (the TOML section, the CLI choice), title, gains record class
    (with ctrl_id, preset(name), packed(vehicle, design_yaw_rad=…), to_dict()), its preset names
    (the first is the default, the last the best tuned one: comparisons fly it), and link: pairs
    of (field, (i, j)) the app offers to move together; tune_log: the auto-tuner searches all its
    gains in log₁₀ (fields of 'log' scale always are)."""

    name: str
    title: str
    gains: type
    presets: tuple[str, ...]
    link: tuple = ()
    tune_log: bool = False  # auto-tuning searches every gain in log₁₀ (quadsim.studies.tune)
    label: str = ""  # the short display name (PD, LQR, SE(3)); default: the name in capitals

    def preset(self, name: str | None = None):
        """The gains of preset `name` (None: the default preset)."""
        return self.gains.preset(self.presets[0] if name is None else name)


REGISTRY: dict[str, ControllerSpec] = {}


def register(spec: ControllerSpec) -> ControllerSpec:
    if spec.name in REGISTRY:
        raise ValueError(f"controller: {spec.name!r} is already registered")
    REGISTRY[spec.name] = spec
    return spec


def label_of(name: str) -> str:
    """The display name of controller `name`: its spec's label, else the name in capitals; any
    other text (an unregistered name, a pinned run's label) unchanged."""
    spec = REGISTRY.get(name)
    if spec is None:
        return str(name)
    return spec.label or spec.name.upper()


def spec_of(name: str) -> ControllerSpec:
    """The registered controller `name`; ValueError listing the choices otherwise."""
    try:
        return REGISTRY[name]
    except (KeyError, TypeError):
        raise ValueError(f"controller: unknown {name!r}; choose from {', '.join(REGISTRY)}") from None
