"""The controller registry: one entry per control law, read by every layer above the kernel (the
Scenario's type check, scenario and gains files, the CLI's choices, the app's widgets, the linear
analysis).

A controller is a frozen gains dataclass whose fields carry their metadata (`gain`: unit, the
widget's range, scale, axis labels), its presets (a `Registry` beside the record) and a
`ControllerSpec` registered with `register`, which also says how the law reads at hover
(`Cascade` or `StateFeedback`) for `quadsim.analysis`. The compiled law is dispatched by the gains
record's `ctrl_id` in `quadsim.kernel.laws`.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, ClassVar, Protocol

import numpy as np

from quadsim.model.fields import declare, declared
from quadsim.model.registry import Registry

if TYPE_CHECKING:
    from quadsim.model.vehicle import Vehicle


def gain(default, *, unit: str, lo: float = 0.0, hi: float = 1.0, scale: str = "lin", labels: tuple = (),
         help: str = "", choices: tuple = (), note: str = "", group: str = ""):
    """A gains field with its metadata (`quadsim.model.fields.declare`): unit, the widget's range
    [lo, hi] (soft: a wider value is valid where the record's check allows, and widens the widget),
    scale 'lin' or 'log' (a weight typed as a number, with a log₁₀ slider), labels of the vector's
    entries, choices of a text field (a dropdown); a bool is a checkbox. note: the comment a
    gains file writes after the entry (default: the labels and the unit, else the help). group: the
    loop (or other group) the gain belongs to, as the app titles the folder it shows them in."""
    return declare(default, doc=help, unit=unit, lo=lo, hi=hi, scale=scale, labels=labels, choices=choices, note=note,
                group=group)


def require_crazyflie(vehicle, law: str) -> None:
    """Refuse, naming `vehicle`, a vehicle a firmware law cannot fly: its commands are PWM, so it needs
    an identified Crazyflie with the firmware's PWM range (`law`: how the message names the law)."""
    from quadsim.model._validate import FieldError

    if not vehicle.identified or vehicle.pwm_range == (0.0, 0.0):
        raise FieldError("vehicle", f"{law} needs an identified Crazyflie with the firmware's PWM range "
                         "(e.g. Vehicle.preset('cf2x_L250'), --vehicle cf2x_L250)")


def gain_fields(cls_or_obj) -> list[dataclasses.Field]:
    """The gains fields of a record (declared with `gain`), in order."""
    return declared(cls_or_obj)


def with_entries(gains, entries, values):
    """A copy of the gains record with vector entries set: entries [(field, index)], values the
    same length (each record checks its new values)."""
    vals: dict[str, list] = {}
    for (name, idx), x in zip(entries, values, strict=True):
        vals.setdefault(name, list(getattr(gains, name)))[idx] = float(x)
    return dataclasses.replace(gains, **{k: tuple(v) for k, v in vals.items()})


class GainsRecord(Protocol):
    """What every controller's gains record provides (beside its `gain` fields and PRESETS)."""

    name: ClassVar[str]  # the registry name, the TOML section
    ctrl_id: ClassVar[int]  # the compiled law's id (quadsim.kernel.laws)

    def packed(self, vehicle: Vehicle, *, design_yaw_rad: float = 0.0) -> np.ndarray: ...

    def to_dict(self) -> dict: ...

    @classmethod
    def preset(cls, name: str) -> GainsRecord: ...


@dataclass(frozen=True)
class Cascade:
    """The law at hover, linearised, is the report's cascaded PD with these gains (per world axis
    x, y, z and body axis roll, pitch, yaw; the attitude gains multiply the inertia).
    outer_at_inner_rate: the position loop runs at the inner (attitude) rate, as a single-loop law."""

    kp_pos: tuple
    kd_pos: tuple
    kp_att: tuple
    kd_att: tuple
    outer_at_inner_rate: bool = False


@dataclass(frozen=True)
class StateFeedback:
    """The law at hover, linearised, is u = K(q_des − q) on the 12-state hover model:
    gain_matrix(model_vehicle, yaw_rad) -> K (4, 12), u = (F − m·g, M1, M2, M3)."""

    gain_matrix: Callable[..., np.ndarray]


@dataclass(frozen=True)
class FirmwareCascade:
    """The law at hover, linearised, is the Crazyflie firmware's PID cascade with these gains
    (`FirmwarePIDGains`): discrete loops at their own rates, analysed as such
    (`quadsim.analysis.firmware_pid`)."""

    gains: Any


@dataclass(frozen=True)
class ControllerSpec:
    """A registered controller: what every layer above the kernel knows of it.

    Attributes
    ----------
    name : str
        The registry name, the gains file's TOML section, the CLI's choice.
    title : str
        A one-line description.
    gains : type[GainsRecord]
        The gains record class (ctrl_id, preset(name), packed(vehicle, design_yaw_rad=…), to_dict()).
    presets : tuple of str
        Its preset names (those of the record's PRESETS registry): the first is the default, the
        last the best tuned one, which comparisons fly.
    link : tuple
        Pairs (field, (i, j)) of entries the app offers to move together ("Link roll & pitch").
    tune_log : bool
        The auto-tuner searches every gain in log₁₀ (fields of 'log' scale always are).
    label : str
        The short display name (PD, LQR, SE(3)); default: the name in capitals.
    linearised : callable or None
        gains -> `Cascade`, `StateFeedback` or `FirmwareCascade`: the law at hover for the linear
        analysis (None: the analysis says it has none for this controller).
    preset_titles, reset_label
        How the app titles a preset, and its button when one preset is left.
    rates_hz : (outer, inner) or None
        The loop rates [Hz] the controller runs at on its own hardware (the Crazyflie firmware's
        for Mellinger): what the CLI and the app fly it at unless rates are given. None: the
        simulation settings' rates.

    Examples
    --------
    >>> from quadsim.model.controllers import REGISTRY
    >>> spec = REGISTRY["pd"]
    >>> spec.gains.__name__, spec.presets, spec.preset("report") == spec.gains()
    ('PDGains', ('report', 'tuned'), True)
    >>> type(spec.linearised(spec.preset())).__name__
    'Cascade'
    """

    name: str
    title: str
    gains: type[GainsRecord]
    presets: tuple[str, ...]
    link: tuple = ()
    tune_log: bool = False  # auto-tuning searches every gain in log₁₀ (quadsim.studies.tune)
    label: str = ""  # the short display name (PD, LQR, SE(3)); default: the name in capitals
    linearised: Callable[..., Cascade | StateFeedback | FirmwareCascade] | None = None
    preset_titles: tuple[tuple[str, str], ...] = ()  # (preset, how the app titles it), e.g. "report Table 1"
    reset_label: str = ""  # the app's button when one preset is left (default "Reset to <its title>")
    rates_hz: tuple[float, float] | None = None  # (outer, inner) rates it runs at on its vehicle (CLI and app default)

    def preset(self, name: str | None = None):
        """The gains of preset `name` (None: the default preset)."""
        return self.gains.preset(self.presets[0] if name is None else name)

    def flies(self, vehicle: Vehicle) -> bool:
        """True when the law can fly `vehicle` (a gains record's `check_vehicle` may refuse some)."""
        check = getattr(self.gains, "check_vehicle", None)
        if check is None:
            return True
        try:
            check(vehicle)
        except ValueError:
            return False
        return True

    def own_preset(self, vehicle_name: str | None) -> str | None:
        """The preset named after a catalogue vehicle, 'firmware-<vehicle>' (the firmware's defaults
        for that Crazyflie), if the controller has one: the one place that rule is written."""
        own = f"firmware-{vehicle_name}"
        return own if vehicle_name is not None and own in self.presets else None

    def preset_for(self, vehicle: Vehicle):
        """The gains a comparison flies on `vehicle`: its own preset (`own_preset`, e.g.
        'firmware-cf2x_L250' on that Crazyflie), else the best tuned one (the last preset)."""
        from quadsim.model.vehicles import name_of

        return self.preset(self.own_preset(name_of(vehicle)) or self.presets[-1])


REGISTRY: Registry[ControllerSpec] = Registry("controller")
"""Every controller by name: its gains record, presets, TOML section, compiled law and analysis form."""


def register(spec: ControllerSpec) -> ControllerSpec:
    """Add a controller to the registry (docs/extending.md).

    Parameters
    ----------
    spec : ControllerSpec
        The controller; its name must be new.

    Returns
    -------
    ControllerSpec
        spec itself.

    Raises
    ------
    ValueError
        If a controller of that name is registered already.

    Examples
    --------
    >>> from quadsim.model.controllers import PDGains, REGISTRY
    >>> register(ControllerSpec("pd", "another PD", PDGains, ("report",)))
    Traceback (most recent call last):
    ...
    ValueError: controller: 'pd' is already registered
    >>> list(REGISTRY)
    ['pd', 'lqr', 'se3', 'mellinger', 'pid']
    """
    return REGISTRY.register(spec.name, spec)


def gains_types() -> tuple[type, ...]:
    """The gains classes of every registered controller."""
    return tuple(s.gains for s in REGISTRY.values())


def presets_of(record: str) -> Registry:
    """A record's preset registry (a new one): `PRESETS = presets_of("pd")`, then
    `PRESETS.register(name, gains)` beside the record, the default first."""
    return Registry("preset", scope=record)


def label_of(name: str) -> str:
    """The display name of controller `name`: its spec's label, else the name in capitals; any
    other text (an unregistered name, a pinned run's label) unchanged."""
    spec = REGISTRY.get(name)
    if spec is None:
        return str(name)
    return spec.label or spec.name.upper()


def spec_of(name: str) -> ControllerSpec:
    """The registered controller of a name.

    Parameters
    ----------
    name : str
        A registry name ("pd", "lqr", "se3", or one registered later).

    Returns
    -------
    ControllerSpec
        Its entry: title, gains record class, presets, links, linearised form.

    Raises
    ------
    ValueError
        For a name that is not registered (the message lists the registered ones).

    Examples
    --------
    >>> spec_of("lqr").presets, spec_of("se3").label
    (('report', 'tuned'), 'SE(3)')
    >>> spec_of("indi")
    Traceback (most recent call last):
    ...
    quadsim.model._validate.FieldError: controller: unknown 'indi'; choose from pd, lqr, se3, mellinger, pid
    """
    return REGISTRY.entry(name)
