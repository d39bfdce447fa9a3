"""Files: gains as human-editable TOML (the format the app saves and loads, and `--gains` reads),
whole scenarios as JSON (`quadsim run --scenario`), and a run's samples as CSV.

Gains file:
    controller = "pd"            # or "lqr", "se3" (controllers.REGISTRY)
    [pd]
    kp_pos = [6.19, 9.0, 18.5]   # x, y, z [1/s²]
    ...
    [trajectory]                 # optional: the path to fly (name and parameters)
    name = "minsnap"
    waypoints = [[0.0, 0.0, 0.0], [1.0, 0.5, 0.5]]
    [disturbance]                # optional: the world (quadsim.model.disturbance)

Scenario file (`scenario_to_dict`; floats written with repr, so they read back exactly):
    {"quadsim_version": "0.1.0", "trajectory": {"name": "diamond", "length_m": 1.0, ...},
     "controller": {"name": "pd", "kp_pos": [...], ...}, "vehicle": {...every Vehicle field},
     "config": {...every SimConfig field}, "start_m": [x, y, z] or null, "stop_m": [x, y, z] or null}

Reading either kind reports every problem at once (`FileErrors`). How: each value is first checked
for its JSON/TOML type against the field's default (number, list of numbers, true/false, string,
or null where the default is None); then the record is built, and while it raises, the error
(a `FieldError`: the field's path, the element's index, the message) is kept and that field
(element) is set back to its default before building again. So every bad value is reported once, in the context of the
other fields' values (rules relating two fields included), and the rules themselves live only in
the records (`quadsim/model/_validate.py`).
"""

from __future__ import annotations

import csv
import json
import math
import tomllib
from collections.abc import Mapping
from dataclasses import MISSING, fields
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from quadsim.model import _validate as v
from quadsim.model._validate import FieldError
from quadsim.model.config import SimConfig
from quadsim.model.controllers import REGISTRY, gain_fields
from quadsim.model.disturbance import Disturbance, Gust, Turbulence
from quadsim.model.fields import fields_dict
from quadsim.model.scenario import Scenario, scenario_rule_errors
from quadsim.model.trajectories import TRAJECTORIES, DiamondHelix
from quadsim.model.vehicle import Vehicle
from quadsim.simulation.serialize import SCENARIO_KEYS, disturbance_to_dict, scenario_to_dict


class GainsFile(NamedTuple):
    """What a gains file holds: the gains record, and the Disturbance and Trajectory of its
    optional [disturbance] and [trajectory] tables (None when absent)."""

    gains: object
    disturbance: object
    trajectory: object


class FileErrors(ValueError):
    """Every problem found in a gains or scenario file.

    str(): one line, the error itself if there is one, else "N errors: " and the errors joined
    by "; ".

    Parameters
    ----------
    errors : list of str
        The problems, each naming its field (e.g. "gains.pd.kp_pos[1]: must be >= 0, got -2.0").

    Attributes
    ----------
    errors : list of str
        The problems, as given (each made a str).

    Examples
    --------
    >>> from quadsim.files.formats import FileErrors
    >>> e = FileErrors(["gains.pd.kp_pos[1]: must be >= 0, got -2.0", "gains.pd.foo: unknown field"])
    >>> len(e.errors), str(e).split(":")[0], isinstance(e, ValueError)
    (2, '2 errors', True)
    """

    def __init__(self, errors: list[str]):
        self.errors = [str(e) for e in errors]
        text = self.errors[0] if len(self.errors) == 1 else f"{len(self.errors)} errors: " + "; ".join(self.errors)
        super().__init__(text)


def _show(x) -> str:
    """A value as the file would spell it (true, null, "text", [1, 2])."""
    try:
        return json.dumps(x)
    except (TypeError, ValueError):
        return repr(x)


def _is_number(x) -> bool:
    return isinstance(x, int | float) and not isinstance(x, bool)


def _init_defaults(cls) -> dict:
    """{field: default} of a record class's constructor fields."""
    out = {}
    for f in fields(cls):
        if f.init:
            out[f.name] = f.default_factory() if f.default_factory is not MISSING else f.default
    return out


def _check_types(values: dict, defaults: dict, prefix: str, errors: list[str], list_fields=()) -> dict:
    """The entries of `values` whose JSON/TOML type fits the field's default (number, list of
    numbers, true/false, string; null where the default is None); an error for each other one."""
    ok = {}
    for key, val in values.items():
        d = defaults[key]
        name = f"{prefix}{key}"
        if isinstance(d, bool):
            good = isinstance(val, bool)
            if not good:
                errors.append(f"{name}: expected true or false, got {_show(val)}")
        elif isinstance(d, str):
            good = isinstance(val, str)
            if not good:
                errors.append(f"{name}: expected a string, got {_show(val)}")
        elif isinstance(d, tuple | list) and d and isinstance(d[0], tuple | list):  # a list of points
            good = isinstance(val, list | tuple) and all(
                isinstance(p, list | tuple) and len(p) == len(d[0]) and all(_is_number(x) for x in p) for p in val)
            if not good:
                errors.append(f"{name}: expected a list of [x, y, z] points, got {_show(val)}")
        elif isinstance(d, tuple | list):
            good = isinstance(val, list | tuple)
            if not good:
                errors.append(f"{name}: expected a list of {len(d)} numbers, got {_show(val)}")
            else:
                bad = [i for i, x in enumerate(val) if not _is_number(x)]
                for i in bad:
                    errors.append(f"{name}[{i}]: expected a number, got {_show(val[i])}")
                if bad and len(val) == len(d):  # check the other elements' values too
                    val = [d[i] if i in bad else x for i, x in enumerate(val)]
                good = not bad or len(val) == len(d)
        else:  # a number, or (default None) a number or null; a list of numbers where list_fields allows
            good = _is_number(val) or (d is None and (val is None or (
                key in list_fields and isinstance(val, list | tuple) and all(_is_number(x) for x in val))))
            if not good:
                errors.append(f"{name}: expected a number{' or null' if d is None else ''}, got {_show(val)}")
        if good:
            ok[key] = val
    return ok


def _build(cls, values: dict, record_prefix: str, file_prefix: str, errors: list[str]):
    """cls(**values) with every value error collected (see the module docstring); None if any."""
    defaults = _init_defaults(cls)
    vals = dict(values)
    blamed: set = set()
    n_errors = len(errors)
    while True:
        try:
            rec = cls(**vals)
        except FieldError as exc:
            errors.append(str(exc.moved(record_prefix, file_prefix)))
            field = exc.path[len(record_prefix):] if exc.path.startswith(record_prefix) else None
            index = exc.index
            if field not in vals or (field, index) in blamed:
                return None  # cannot set the blamed value back to its default: stop here
            blamed.add((field, index))
            val, dflt = vals[field], defaults[field]
            if (index is not None and isinstance(val, list | tuple) and isinstance(dflt, tuple)
                    and len(val) == len(dflt) and index < len(val)):
                vals[field] = [*val[:index], dflt[index], *val[index + 1:]]
            else:
                del vals[field]
            continue
        return rec if len(errors) == n_errors else None


def _record(cls, section, record_prefix: str, file_prefix: str, errors: list[str], *, skip=(), list_fields=()):
    """A record from a file's table `section`: unknown keys, types and values all checked."""
    if not isinstance(section, dict):
        errors.append(f"{file_prefix.rstrip('.')}: expected a table, got {_show(section)}")
        return None
    defaults = _init_defaults(cls)
    values = {}
    for key, val in section.items():
        if key in skip:
            continue
        if key not in defaults:
            errors.append(f"{file_prefix}{key}: unknown field; expected {', '.join(defaults)}")
        else:
            values[key] = val
    n_errors = len(errors)
    values = _check_types(values, defaults, file_prefix, errors, list_fields)
    rec = _build(cls, values, record_prefix, file_prefix, errors)
    return rec if len(errors) == n_errors else None


def _toml_value(x) -> str:
    if isinstance(x, bool | np.bool_):
        return "true" if x else "false"
    if isinstance(x, str):
        return json.dumps(x)
    if isinstance(x, list | tuple):
        return "[" + ", ".join(_toml_value(e) for e in x) + "]"
    if isinstance(x, int | np.integer):
        return str(int(x))
    f = float(x)
    if not math.isfinite(f):
        raise ValueError(f"gains: cannot write non-finite value {f}")
    return repr(f)


def _unit_note(gains, key: str) -> str:
    """The comment after a gains entry, from the field's metadata: its note, else the entry labels
    and unit, else its doc."""
    meta: Mapping[str, Any] = {f.name: f.metadata for f in gain_fields(gains)}.get(key, {})
    if meta.get("note"):
        return meta["note"]
    labels = ", ".join(meta.get("labels", ()))
    unit = f" [{meta['unit']}]" if meta.get("unit") else ""
    return (labels + unit).strip() or meta.get("doc", "")


def gains_to_toml(gains, *, trajectory=None, disturbance=None) -> str:
    """TOML text of a gains record, and of a trajectory and a disturbance if given.

    The trajectory and disturbance go into their [trajectory] and [disturbance] tables; None
    values are left out, TOML has no null, and read back as the defaults they are. Floats are
    written exactly: reading the text back gives equal records.

    Parameters
    ----------
    gains : PDGains, LQRGains or SE3Gains
        The gains record (its `name` is the file's controller and section).
    trajectory : Trajectory or None, default None
        A trajectory to write as [trajectory].
    disturbance : Disturbance or None, default None
        A disturbance to write as [disturbance] (a calm one is left out).

    Returns
    -------
    str
        The TOML text, each gains entry commented with its labels and unit.

    Examples
    --------
    >>> from quadsim.files.formats import gains_from_toml, gains_to_toml
    >>> from quadsim.model.controllers import PDGains
    >>> text = gains_to_toml(PDGains(kp_pos=(7.0, 9.0, 18.5)))
    >>> print(text.splitlines()[4])
    kp_pos = [7.0, 9.0, 18.5]  # x, y, z [1/s²]
    >>> gains_from_toml(text) == PDGains(kp_pos=(7.0, 9.0, 18.5))
    True
    """
    lines = ["# quadsim gains file: edit freely; read by `quadsim run --gains` and the app",
             f"controller = {json.dumps(gains.name)}", "", f"[{gains.name}]"]
    for key, val in gains.to_dict().items():
        lines.append(f"{key} = {_toml_value(val)}  # {_unit_note(gains, key)}".rstrip(" #"))
    if trajectory is not None:
        lines += ["", "[trajectory]", f"name = {json.dumps(trajectory.name)}"]
        for key, val in fields_dict(trajectory).items():
            if val is not None:
                lines.append(f"{key} = {_toml_value(val)}")
    if disturbance is not None and not disturbance.calm:
        d = disturbance_to_dict(disturbance)
        lines += ["", "[disturbance]"] + [f"{k} = {_toml_value(x)}" for k, x in d.items()
                                          if x is not None and not isinstance(x, dict)]
        for sub in ("gust", "turbulence"):
            if d[sub] is not None:
                lines += ["", f"[disturbance.{sub}]"] + [f"{k} = {_toml_value(x)}" for k, x in d[sub].items()
                                                        if x is not None]
    return "\n".join(lines) + "\n"


def gains_from_toml(text: str, *, controller: str | None = None):
    """Gains record from TOML text.

    Every section present is checked, not only the one used.

    Parameters
    ----------
    text : str
        The TOML text (`gains_to_toml`'s format).
    controller : str or None, default None
        If given, the file's controller must be this one.

    Returns
    -------
    PDGains, LQRGains or SE3Gains
        The gains of the file's controller (missing fields: defaults).

    Raises
    ------
    FileErrors
        Listing every problem found (a ValueError), each naming its field.

    Examples
    --------
    >>> from quadsim.files.formats import FileErrors, gains_from_toml
    >>> gains_from_toml('controller = "pd"\\n[pd]\\nkd_pos = [7, 7, 20]\\n').kd_pos
    (7.0, 7.0, 20.0)
    >>> try:
    ...     gains_from_toml('controller = "pd"\\n[pd]\\nkp_pos = [1, -2, 3]\\nfoo = 1\\n')
    ... except FileErrors as e:
    ...     print("\\n".join(e.errors))
    gains.pd.foo: unknown field; expected kp_pos, kd_pos, kp_att, kd_att
    gains.pd.kp_pos[1]: must be >= 0, got -2.0
    """
    return gains_file_from_toml(text, controller=controller)[0]


def gains_file_from_toml(text: str, *, controller: str | None = None) -> GainsFile:
    """GainsFile(gains, disturbance or None, trajectory or None) of a gains TOML text.

    Its gains, its `[disturbance]` table (with optional `[disturbance.gust]` and
    `[disturbance.turbulence]`) and its `[trajectory]` table, parsed once.

    Parameters
    ----------
    text : str
        The TOML text.
    controller : str or None, default None
        If given, the file's controller must be this one.

    Returns
    -------
    GainsFile
        (gains, disturbance, trajectory); None for an absent table.

    Raises
    ------
    FileErrors
        Listing every problem found, each naming its field (malformed TOML included).

    Examples
    --------
    >>> from quadsim.files.formats import gains_file_from_toml, gains_to_toml
    >>> from quadsim.model.controllers import LQRGains
    >>> from quadsim.model.disturbance import Disturbance
    >>> from quadsim.model.trajectories import Hover
    >>> text = gains_to_toml(LQRGains.preset("tuned"), trajectory=Hover(), disturbance=Disturbance(wind_mps=(1, 0, 0)))
    >>> f = gains_file_from_toml(text)
    >>> type(f.gains).__name__, f.trajectory.name, f.disturbance.wind_mps
    ('LQRGains', 'hover', (1.0, 0.0, 0.0))
    """
    try:
        doc = tomllib.loads(text)
    except (ValueError, RecursionError) as exc:  # TOMLDecodeError is a ValueError
        raise FileErrors([f"gains: malformed TOML ({str(exc)[:160]})"]) from None
    errors: list[str] = []
    name = doc.get("controller")
    sections = [k for k in doc if k in REGISTRY]
    if name is None:
        if len(sections) != 1:
            errors.append(f"gains.controller: missing; say controller = one of {', '.join(map(json.dumps, REGISTRY))}")
        else:
            name = sections[0]
    elif not isinstance(name, str) or name not in REGISTRY:
        errors.append(f"gains.controller: unknown {name!r}; choose from {', '.join(REGISTRY)}")
        name = None
    if name is not None and controller is not None and controller != name:
        errors.append(f"gains.controller: file is for {name!r} but {controller!r} was asked for")
    known = ("controller", "disturbance", "trajectory")
    errors += [f"gains.{k}: unknown key" for k in doc if k not in REGISTRY and k not in known]
    disturbance = trajectory = None
    if "disturbance" in doc:
        disturbance = disturbance_from_dict(doc["disturbance"], "disturbance.", errors)
    if "trajectory" in doc:
        trajectory = trajectory_from_dict({"trajectory": doc["trajectory"]}, errors, where="")
    parsed = {}
    for key in sections + ([name] if name is not None and name not in sections else []):
        prefix = f"gains.{key}."
        parsed[key] = _record(REGISTRY[key].gains, doc.get(key, {}), prefix, prefix, errors)
    if errors:
        raise FileErrors(errors)
    assert name is not None  # a missing or unknown name is an error above
    return GainsFile(parsed[name], disturbance, trajectory)


def save_gains(gains, path: str | Path, *, trajectory=None, disturbance=None) -> Path:
    """Write a gains file (`gains_to_toml`).

    Parameters
    ----------
    gains : PDGains, LQRGains or SE3Gains
        The gains record.
    path : str or Path
        The file to write (UTF-8).
    trajectory, disturbance : Trajectory, Disturbance or None, default None
        Written as the file's [trajectory] and [disturbance] tables if given.

    Returns
    -------
    Path
        The path written.

    Raises
    ------
    ValueError
        Naming the output if it cannot be written.

    Examples
    --------
    >>> import tempfile, pathlib
    >>> from quadsim.files.formats import load_gains, save_gains
    >>> from quadsim.model.controllers import PDGains
    >>> path = save_gains(PDGains(), pathlib.Path(tempfile.mkdtemp()) / "pd.toml")
    >>> path.name, load_gains(path) == PDGains()
    ('pd.toml', True)
    """
    path = Path(path)
    try:
        path.write_text(gains_to_toml(gains, trajectory=trajectory, disturbance=disturbance), encoding="utf-8")
    except OSError as exc:
        raise ValueError(f"output: cannot write {path}: {exc.strerror or exc}") from None
    return path


def _read_text(path: str | Path, what: str) -> str:
    """A UTF-8 text file; ValueError naming `what` if it cannot be read."""
    try:
        return Path(path).read_text(encoding="utf-8")
    except OSError as exc:
        raise ValueError(f"{what}: cannot read {path}: {exc.strerror or exc}") from None
    except UnicodeDecodeError:
        raise ValueError(f"{what}: {path} is not UTF-8 text") from None


def load_gains(path: str | Path, *, controller: str | None = None):
    """Gains record of a gains TOML file (`gains_from_toml`).

    Parameters
    ----------
    path : str or Path
        The file (UTF-8 TOML).
    controller : str or None, default None
        If given, the file's controller must be this one.

    Returns
    -------
    PDGains, LQRGains or SE3Gains
        The file's gains.

    Raises
    ------
    ValueError
        Naming gains if the file cannot be read; `FileErrors` listing every problem found.

    Examples
    --------
    >>> import tempfile, pathlib
    >>> from quadsim.files.formats import load_gains, save_gains
    >>> from quadsim.model.controllers import SE3Gains
    >>> path = save_gains(SE3Gains(), pathlib.Path(tempfile.mkdtemp()) / "se3.toml")
    >>> load_gains(path, controller="se3") == SE3Gains()
    True
    """
    return gains_from_toml(_read_text(path, "gains"), controller=controller)


def load_gains_file(path: str | Path, *, controller: str | None = None):
    """GainsFile(gains, disturbance, trajectory) of a gains TOML file (`gains_file_from_toml`).

    Parameters
    ----------
    path : str or Path
        The file (UTF-8 TOML).
    controller : str or None, default None
        If given, the file's controller must be this one.

    Returns
    -------
    GainsFile
        (gains, disturbance, trajectory); None for an absent table.

    Raises
    ------
    ValueError
        Naming gains if the file cannot be read; `FileErrors` listing every problem found.

    Examples
    --------
    >>> import tempfile, pathlib
    >>> from quadsim.files.formats import load_gains_file, save_gains
    >>> from quadsim.model.controllers import PDGains
    >>> from quadsim.model.trajectories import Hover
    >>> path = save_gains(PDGains(), pathlib.Path(tempfile.mkdtemp()) / "pd.toml", trajectory=Hover())
    >>> f = load_gains_file(path)
    >>> f.trajectory == Hover(), f.disturbance
    (True, None)
    """
    return gains_file_from_toml(_read_text(path, "gains"), controller=controller)


def disturbance_from_dict(section, file_prefix: str, errors: list[str]):
    """The Disturbance of a table (missing keys: defaults); problems appended to `errors`."""
    if not isinstance(section, dict):
        errors.append(f"{file_prefix.rstrip('.')}: expected a table, got {_show(section)}")
        return None
    n = len(errors)
    parts = {}
    for key, cls in (("gust", Gust), ("turbulence", Turbulence)):
        sub = section.get(key)
        parts[key] = None if sub is None else _record(cls, sub, f"disturbance.{key}.", f"{file_prefix}{key}.", errors,
                                                      list_fields=("sigma_mps", "length_m"))
    rec = _record(Disturbance, section, "disturbance.", file_prefix, errors, skip=("gust", "turbulence"))
    if rec is None or len(errors) != n:
        return None
    return rec.with_(**parts)


def _named_record(d: dict, key: str, classes: Mapping[str, type], record_prefix, errors: list[str], default,
                  scope="scenario."):
    """The trajectory or controller of a scenario dict: a table with "name" (one of `classes`)
    and that record's fields; `default` if the key is absent. Messages name scope + key."""
    if key not in d:
        return default()
    section = d[key]
    where = f"{scope}{key}"
    if not isinstance(section, dict):
        errors.append(f"{where}: expected a table with a name, got {_show(section)}")
        return None
    name = section.get("name")
    if name is None:
        errors.append(f"{where}.name: missing; choose from {', '.join(classes)}")
        return None
    if not isinstance(name, str) or name not in classes:
        errors.append(f"{where}.name: unknown {_show(name)}; choose from {', '.join(classes)}")
        return None
    return _record(classes[name], section, record_prefix(name), f"{where}.", errors, skip=("name",))


def trajectory_from_dict(d: dict, errors: list[str], *, where: str = "scenario."):
    """The Trajectory of d["trajectory"] (a table with its name and parameters; missing parameters
    take their defaults), or None with the problems appended to `errors`, each named where + field."""
    return _named_record(d, "trajectory", TRAJECTORIES, lambda name: "trajectory.", errors, DiamondHelix, scope=where)


def _point(d: dict, key: str, errors: list[str]):
    """start_m / stop_m of a scenario dict: null or 3 finite numbers."""
    val = d.get(key)
    if val is None:
        return None
    n_errors = len(errors)
    ok = _check_types({key: val}, {key: (0.0, 0.0, 0.0)}, "scenario.", errors)
    if len(errors) > n_errors:
        return None
    try:
        return v.vector(f"scenario.{key}", ok[key], 3)
    except ValueError as exc:
        errors.append(str(exc))
        return None


def scenario_from_dict(d: dict):
    """The Scenario a dict of `scenario_to_dict` describes.

    A missing key or field takes its default (so a hand-written file may name only what
    differs); an unknown one is an error.

    Parameters
    ----------
    d : dict
        The scenario's table (JSON object).

    Returns
    -------
    Scenario
        The scenario.

    Raises
    ------
    FileErrors
        Listing every problem found, each naming its field
        (e.g. "scenario.vehicle.foo: unknown field; expected mass_kg, ...").

    Examples
    --------
    >>> from quadsim.files.formats import scenario_from_dict
    >>> scenario_from_dict({"vehicle": {"mass_kg": 0.032}}).vehicle.mass_kg
    0.032
    >>> scenario_from_dict({"vehicle": {"foo": 1}})
    Traceback (most recent call last):
    ...
    quadsim.files.formats.FileErrors: scenario.vehicle.foo: unknown field; expected mass_kg, gravity_mps2, ...
    """
    if not isinstance(d, dict):
        raise FileErrors([f"scenario: expected a table (JSON object), got {_show(d)}"])
    errors: list[str] = []
    errors += [f"scenario.{k}: unknown field; expected {', '.join(SCENARIO_KEYS)}" for k in d if k not in SCENARIO_KEYS]
    version = d.get("quadsim_version")
    if version is not None and not isinstance(version, str):
        errors.append(f"scenario.quadsim_version: expected a string, got {_show(version)}")
    traj = trajectory_from_dict(d, errors)
    gains_classes = {n: s.gains for n, s in REGISTRY.items()}
    ctrl = _named_record(d, "controller", gains_classes, lambda name: f"gains.{name}.", errors, REGISTRY["pd"].gains)
    parts = {}
    for key, cls in (("vehicle", Vehicle), ("config", SimConfig)):
        parts[key] = _record(cls, d.get(key, {}), f"{key}.", f"scenario.{key}.", errors)
    model = None
    if d.get("model") is not None:
        model = _record(Vehicle, d["model"], "vehicle.", "scenario.model.", errors)
    disturbance = disturbance_from_dict(d.get("disturbance", {}), "scenario.disturbance.", errors)
    start, stop = _point(d, "start_m", errors), _point(d, "stop_m", errors)
    euler, vel0 = _point(d, "initial_euler_rad", errors), _point(d, "initial_velocity_mps", errors)
    if traj is not None and parts["config"] is not None and disturbance is not None:
        rules = scenario_rule_errors(traj, parts["config"], disturbance, start)
        errors += [str(e.moved("", "scenario.")) for e in rules]
    if errors:
        raise FileErrors(errors)
    return Scenario(trajectory=traj, gains=ctrl, vehicle=parts["vehicle"], config=parts["config"],
                    start_m=start, stop_m=stop, controller_vehicle=model, disturbance=disturbance,
                    initial_euler_rad=euler, initial_velocity_mps=vel0)


def save_scenario(path: str | Path, sc) -> Path:
    """Write a Scenario as a JSON scenario file (`scenario_to_dict`, strict JSON, exact floats).

    Parameters
    ----------
    path : str or Path
        The file to write (UTF-8).
    sc : Scenario
        The scenario.

    Returns
    -------
    Path
        The path written.

    Raises
    ------
    ValueError
        Naming scenario if the file cannot be written.

    Examples
    --------
    >>> import tempfile, pathlib
    >>> from quadsim.files.formats import load_scenario, save_scenario
    >>> from quadsim.model.trajectories import Hover
    >>> from quadsim.model.scenario import Scenario
    >>> sc = Scenario(trajectory=Hover(duration_s=1.0))
    >>> path = save_scenario(pathlib.Path(tempfile.mkdtemp()) / "sc.json", sc)
    >>> path.name, load_scenario(path) == sc
    ('sc.json', True)
    """
    path = Path(path)
    try:
        path.write_text(dumps_json(scenario_to_dict(sc), indent=1) + "\n", encoding="utf-8")
    except OSError as exc:
        raise ValueError(f"scenario: cannot write {path}: {exc.strerror or exc}") from None
    return path


def load_scenario(path: str | Path):
    """The Scenario of a JSON file.

    The file holds a bare scenario dict, or any object with a "scenario" key (a
    Result.summary(): `quadsim run --json` output, `quadsim export`'s run.json, the app's summary.json).

    Parameters
    ----------
    path : str or Path
        The file (UTF-8 JSON).

    Returns
    -------
    Scenario
        The scenario.

    Raises
    ------
    ValueError
        Naming scenario if the file cannot be read; `FileErrors` for invalid JSON or listing
        every problem of the scenario.

    Examples
    --------
    >>> import tempfile, pathlib
    >>> from quadsim.files.formats import load_scenario
    >>> path = pathlib.Path(tempfile.mkdtemp()) / "sc.json"
    >>> _ = path.write_text('{"scenario": {"vehicle": {"mass_kg": 0.032}}}')
    >>> load_scenario(path).vehicle.mass_kg
    0.032
    """
    return scenario_from_json(_read_text(path, "scenario"), source=str(path))


def scenario_from_json(text: str, *, source: str = "the text"):
    """The Scenario of JSON text (what `load_scenario` reads from a file)."""
    try:
        doc = json.loads(text)
    except (ValueError, RecursionError) as exc:  # JSONDecodeError, the int-digit limit, deep nesting
        raise FileErrors([f"scenario: {source} is not valid JSON ({type(exc).__name__}: {str(exc)[:120]})"]) from None
    if isinstance(doc, dict) and "scenario" in doc:
        doc = doc["scenario"]
    return scenario_from_dict(doc)


def json_safe(obj):
    """obj with every non-finite float (NaN, ±inf) replaced by None, recursively through dicts,
    lists and tuples: strict JSON (`json.dumps(..., allow_nan=False)`) then accepts it."""
    if isinstance(obj, dict):
        return {k: json_safe(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [json_safe(v) for v in obj]
    if isinstance(obj, float | np.floating):
        return float(obj) if math.isfinite(obj) else None
    return obj


def dumps_json(obj, **kw) -> str:
    """Strict JSON text of obj (non-finite numbers as null)."""
    return json.dumps(json_safe(obj), allow_nan=False, **kw)


CSV_COLUMNS = ("t,x,y,z,x_des,y_des,z_des,vx,vy,vz,vx_des,vy_des,vz_des,phi,theta,psi,p,q,r,"
               "F,M1,M2,M3,f1,f2,f3,f4,wind_x,wind_y,wind_z,rotor_saturated").split(",")
"""The columns of a run's sample CSV, in order (SI units, radians; `result_table`)."""


def result_table(result) -> np.ndarray:
    """(N, len(CSV_COLUMNS)) array of a Result's samples, in CSV_COLUMNS order (SI units, rad)."""
    r = result
    wind = r.wind_mps if r.wind_mps is not None else np.zeros((len(r.t_s), 3))
    return np.column_stack([r.t_s, r.pos_m, r.ref.pos_m, r.vel_mps, r.ref.vel_mps, r.euler_rad, r.omega_b,
                            r.wrench, r.rotor_thrust_N, wind, r.rotor_saturated.astype(float)])


def write_csv(result, path: str | Path) -> Path:
    """Write the 0.01 s samples of a Result with a header row (CSV_COLUMNS).

    Parameters
    ----------
    result : Result
        A simulated run.
    path : str or Path
        The file to write (UTF-8 CSV; SI units, rad; floats exactly, rotor_saturated as 0 / 1).

    Returns
    -------
    Path
        The path written.

    Raises
    ------
    ValueError
        Naming csv if the file cannot be written.

    Examples
    --------
    >>> import tempfile, pathlib
    >>> from quadsim.files.formats import write_csv
    >>> from quadsim.model.config import SimConfig
    >>> from quadsim.model.trajectories import Hover
    >>> from quadsim.model.scenario import Scenario
    >>> from quadsim.simulation.simulate import simulate
    >>> run = simulate(Scenario(trajectory=Hover(duration_s=1.0), config=SimConfig(max_time_s=0.1)))
    >>> path = write_csv(run, pathlib.Path(tempfile.mkdtemp()) / "run.csv")
    >>> path.read_text().splitlines()[0][:20]
    't,x,y,z,x_des,y_des,'
    """
    path = Path(path)
    table = result_table(result)
    try:
        with path.open("w", newline="", encoding="utf-8") as fh:
            w = csv.writer(fh)
            w.writerow(CSV_COLUMNS)
            for row in table:
                w.writerow([repr(float(x)) for x in row[:-1]] + [int(row[-1])])
    except OSError as exc:
        raise ValueError(f"csv: cannot write {path}: {exc.strerror or exc}") from None
    return path
