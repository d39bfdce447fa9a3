"""Files: gains as human-editable TOML (the format the app saves and loads, and `--gains` reads),
and a run's samples as CSV.

Gains file:
    controller = "pd"            # or "lqr"
    [pd]
    kp_pos = [6.19, 9.0, 18.5]   # x, y, z [1/s²]
    ...
"""

from __future__ import annotations

import csv
import json
import math
import tomllib
from pathlib import Path

import numpy as np

from quadsim.controllers import CONTROLLERS, LQRGains, PDGains

_UNITS = {
    "kp_pos": "x, y, z [1/s²]", "kd_pos": "x, y, z [1/s]", "kp_att": "roll, pitch, yaw [1/s²] (times I)",
    "kd_att": "roll, pitch, yaw [1/s] (times I)",
    "q_diag": "x y z [1/m²], vx vy vz [s²/m²], roll pitch yaw [1/rad²], p q r [s²/rad²]",
    "r_diag": "F, M1, M2, M3 in input_units", "input_units": "physical | acceleration",
    "feedforward": "add the trajectory acceleration to the law",
}


def _toml_value(x) -> str:
    if isinstance(x, bool | np.bool_):
        return "true" if x else "false"
    if isinstance(x, str):
        return json.dumps(x)
    if isinstance(x, list | tuple):
        return "[" + ", ".join(_toml_value(e) for e in x) + "]"
    f = float(x)
    if not math.isfinite(f):
        raise ValueError(f"gains: cannot write non-finite value {f}")
    return repr(f)


def gains_to_toml(gains: PDGains | LQRGains) -> str:
    """TOML text of a gains record (floats written exactly: reading it back gives equal gains)."""
    lines = ["# quadsim gains file: edit freely; read by `quadsim run --gains` and the app",
             f"controller = {json.dumps(gains.name)}", "", f"[{gains.name}]"]
    for key, val in gains.to_dict().items():
        lines.append(f"{key} = {_toml_value(val)}  # {_UNITS.get(key, '')}".rstrip(" #"))
    return "\n".join(lines) + "\n"


def gains_from_toml(text: str, *, controller: str | None = None) -> PDGains | LQRGains:
    """Gains record from TOML text. `controller` (if given) must match the file's."""
    try:
        doc = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ValueError(f"gains: malformed TOML ({exc})") from None
    name = doc.get("controller")
    sections = [k for k in doc if k in CONTROLLERS]
    if name is None:
        if len(sections) != 1:
            raise ValueError("gains.controller: missing; say controller = \"pd\" or \"lqr\"")
        name = sections[0]
    if name not in CONTROLLERS:
        raise ValueError(f"gains.controller: unknown {name!r}; choose from {', '.join(CONTROLLERS)}")
    if controller is not None and controller != name:
        raise ValueError(f"gains.controller: file is for {name!r} but {controller!r} was asked for")
    unknown = [k for k in doc if k not in CONTROLLERS and k != "controller"]
    if unknown:
        raise ValueError(f"gains.{unknown[0]}: unknown key")
    parsed = {}
    for key in {name, *sections}:  # every section present must be valid, not only the one used
        section = doc.get(key, {})
        if not isinstance(section, dict):
            raise ValueError(f"gains.{key}: expected a table")
        parsed[key] = CONTROLLERS[key].from_dict(section)
    return parsed[name]


def save_gains(gains: PDGains | LQRGains, path: str | Path) -> Path:
    path = Path(path)
    path.write_text(gains_to_toml(gains), encoding="utf-8")
    return path


def load_gains(path: str | Path, *, controller: str | None = None) -> PDGains | LQRGains:
    try:
        text = Path(path).read_text(encoding="utf-8")
    except OSError as exc:
        raise ValueError(f"gains: cannot read {path}: {exc.strerror or exc}") from None
    except UnicodeDecodeError:
        raise ValueError(f"gains: {path} is not UTF-8 text") from None
    return gains_from_toml(text, controller=controller)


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
               "F,M1,M2,M3,f1,f2,f3,f4,rotor_saturated").split(",")


def result_table(result) -> np.ndarray:
    """(N, len(CSV_COLUMNS)) array of a Result's samples, in CSV_COLUMNS order (SI units, rad)."""
    r = result
    return np.column_stack([r.t_s, r.pos_m, r.ref.pos_m, r.vel_mps, r.ref.vel_mps, r.euler_rad, r.omega_b,
                            r.wrench, r.rotor_thrust_N, r.rotor_saturated.astype(float)])


def write_csv(result, path: str | Path) -> Path:
    """Write the 0.01 s samples of a Result with a header row (CSV_COLUMNS)."""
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
