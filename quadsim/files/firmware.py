"""Firmware gains as Crazyflie firmware parameters: the Mellinger's `ctrlMel` group, the PID
cascade's `pid_rate`, `pid_attitude`, `velCtlPid` and `posCtlPid` groups, written as the
`firmware_params` block of a crazyswarm2 crazyflies.yaml or as a cflib script, and read back from
such a YAML block (`gains_from_firmware_params`).

Sources (read Aug and Dec 2026):

- bitcraze/crazyflie-firmware 2a18fc29, src/modules/src/controller/controller_mellinger.c
  l. 359-436: PARAM_GROUP ctrlMel, 19 parameters, every one PARAM_FLOAT (CTRL_MEL_PARAMS, in the
  group's order). The torque limit ±32000 (l. 315-317) is no parameter.
- the same, src/modules/interface/controller/controller.h l. 31-42 (enum ControllerType:
  AutoSelect 0, PID 1, Mellinger 2, INDI 3, Brescianini 4, Lee 5) and src/modules/src/stabilizer.c
  l. 394-406 (PARAM_GROUP stabilizer: `controller`, PARAM_UINT8): stabilizer.controller = 2 selects
  the Mellinger controller.
- IMRCLab/crazyswarm2 f6154e2d, crazyflie/config/crazyflies.yaml l. 86-112 (`all:
  firmware_params: <group>: {<name>: value}`, `stabilizer: controller: 2 # 1: PID, 2: mellinger`)
  and crazyflie/src/crazyflie_server.cpp l. 368-381 (all.firmware_params, then
  robot_types.<type>.firmware_params, then robots.<name>.firmware_params, the later overriding).
- the same, attitude_pid_controller.c l. 318-450 (PARAM_GROUP pid_attitude: roll_kp … yaw_kff,
  yawMaxDelta, attFiltEn, attFiltCut; pid_rate: roll_kp … yaw_kff, rateFiltEn, omxFiltCut,
  omyFiltCut, omzFiltCut) and position_controller_pid.c (PARAM_GROUP velCtlPid: vxKp … vzKFF;
  posCtlPid: xKp … zKff, thrustBase, thrustMin (PARAM_UINT16), rLimit, pLimit, xVelMax, yVelMax,
  zVelMax): stabilizer.controller = 1 selects the PID. The integral limits and the position and
  velocity loops' D filters are no parameters.
- bitcraze/crazyflie-lib-python 0417fba4, cflib/crazyflie/param.py l. 339-374
  (Param.set_value(complete_name, value): "group.name", a float parameter takes float(value)).

Units: kp_*, kd_*, ki_* act on the desired force [N/m, N·s/m, N/(m·s)]; i_range_xy, i_range_z
[m·s]; mass [kg]. PWM-scaled: massThrust [PWM/N], kR_* [PWM], kw_* [PWM·s/rad], ki_m_* [PWM/s],
kd_omega_rp [PWM·s²/rad]; i_range_m_* bound the attitude integral [s].
"""

from __future__ import annotations

import dataclasses
from typing import Any

from quadsim.model._validate import FieldError
from quadsim.model.controllers import REGISTRY
from quadsim.model.controllers.firmware_pid import FirmwarePIDGains
from quadsim.model.controllers.mellinger import MellingerGains

PID_CONTROLLER = 1  # ControllerTypePID: the value of stabilizer.controller
MELLINGER_CONTROLLER = 2  # ControllerTypeMellinger: the value of stabilizer.controller
TORQUE_PWM_MAX = 32000.0  # the firmware's fixed torque limit [PWM]
# ctrlMel's parameters, in the firmware's order: name -> (MellingerGains field, entry or None)
CTRL_MEL_PARAMS = {
    "kp_xy": ("kp", 0), "kd_xy": ("kd", 0), "ki_xy": ("ki", 0), "i_range_xy": ("i_range", 0),
    "kp_z": ("kp", 2), "kd_z": ("kd", 2), "ki_z": ("ki", 2), "i_range_z": ("i_range", 2),
    "mass": ("mass", None), "massThrust": ("mass_thrust", None),
    "kR_xy": ("kr", 0), "kR_z": ("kr", 2), "kw_xy": ("kw", 0), "kw_z": ("kw", 2),
    "ki_m_xy": ("ki_m", 0), "ki_m_z": ("ki_m", 2), "kd_omega_rp": ("kd_omega", 0),
    "i_range_m_xy": ("i_range_m", 0), "i_range_m_z": ("i_range_m", 2),
}
_PAIRS = {"kp": "kp_xy", "kd": "kd_xy", "ki": "ki_xy", "i_range": "i_range_xy", "kr": "kR_xy", "kw": "kw_xy",
          "ki_m": "ki_m_xy", "kd_omega": "kd_omega_rp", "i_range_m": "i_range_m_xy"}
_POSITION = ("kp", "kd", "ki", "i_range")
# The PID cascade's parameters: group -> {name: (FirmwarePIDGains field, entry or None)}
_TERMS = (("kp", "kp"), ("ki", "ki"), ("kd", "kd"), ("kff", "kff"))
PID_PARAMS: dict[str, dict[str, tuple[str, int | None]]] = {
    "pid_rate": {f"{axis}_{t}": (f"rate_{field}", i) for i, axis in enumerate(("roll", "pitch", "yaw"))
                 for t, field in _TERMS},
    "pid_attitude": {f"{axis}_{t}": (f"att_{field}", i) for i, axis in enumerate(("roll", "pitch", "yaw"))
                     for t, field in _TERMS},
    "velCtlPid": {f"v{axis}{t}": (f"vel_{field}", i) for i, axis in enumerate("xyz")
                  for t, field in (("Kp", "kp"), ("Ki", "ki"), ("Kd", "kd"), ("KFF", "kff"))},
    "posCtlPid": {**{f"{axis}{t}": (f"pos_{field}", i) for i, axis in enumerate("xyz")
                     for t, field in (("Kp", "kp"), ("Ki", "ki"), ("Kd", "kd"), ("Kff", "kff"))},
                  "thrustBase": ("thrust_base", None), "thrustMin": ("thrust_min", None),
                  "rLimit": ("rp_limit", 0), "pLimit": ("rp_limit", 1),
                  "xVelMax": ("vel_max", 0), "yVelMax": ("vel_max", 1), "zVelMax": ("vel_max", 2)},
}
# What the firmware fixes (no parameter holds it): the export refuses other values
_PID_FIXED = ("rate_i_limit", "att_i_limit", "vel_i_limit", "pos_i_limit", "vel_filter_hz", "pos_filter_hz")


def firmware_params(gains: MellingerGains | FirmwarePIDGains, vehicle_name: str | None = None) -> dict:
    """The firmware parameters of Mellinger or PID-cascade gains.

    Parameters
    ----------
    gains : MellingerGains or FirmwarePIDGains
        The gains. Mellinger: the firmware holds one gain for x and y and one for roll and pitch,
        no yaw D term and a fixed torque limit, so the record must fit those. PID: the integral
        limits and the position and velocity loops' D filters are fixed in the firmware, the
        attitude loop's filter has one switch and one cutoff, the rate loop's one switch.
    vehicle_name : str or None, default None
        The crazyswarm2 robot type the parameters are for (None: every robot, `all`).

    Returns
    -------
    dict
        {"robot_type": vehicle_name, "firmware_params": {"stabilizer": {"controller": 2},
        "ctrlMel": {name: float}}}, ctrlMel in the firmware's order (CTRL_MEL_PARAMS); for the PID
        `controller` 1 and the groups of PID_PARAMS.

    Raises
    ------
    ValueError
        A `FieldError` naming gains.mellinger.<field> or gains.pid.<field> for gains the
        firmware cannot hold.

    Examples
    --------
    >>> from quadsim.model.controllers import MellingerGains
    >>> p = firmware_params(MellingerGains())["firmware_params"]
    >>> p["stabilizer"], p["ctrlMel"]["kp_xy"], p["ctrlMel"]["kR_z"], len(p["ctrlMel"])
    ({'controller': 2}, 0.4, 60000.0, 19)
    >>> firmware_params(MellingerGains(kp=(0.4, 0.5, 1.25)))  # doctest: +ELLIPSIS
    Traceback (most recent call last):
    ...
    quadsim.model._validate.FieldError: gains.mellinger.kp: the firmware's kp_xy is one gain for x and y, ...
    """
    if not isinstance(gains, MellingerGains | FirmwarePIDGains):
        raise FieldError("gains", "the firmware export is for MellingerGains or FirmwarePIDGains, got "
                         f"{type(gains).__name__}")
    if vehicle_name is not None and (not isinstance(vehicle_name, str) or not vehicle_name.strip()
                                     or any(c in vehicle_name for c in ":#{}[],\n'\"")):
        raise FieldError("vehicle", f"expected a robot type name, got {vehicle_name!r}")
    if isinstance(gains, FirmwarePIDGains):
        return {"robot_type": vehicle_name, "firmware_params": _pid_params(gains)}
    for field, fw in _PAIRS.items():
        a, b = getattr(gains, field)[:2]
        if a != b:
            axes = "x and y" if field in _POSITION else "roll and pitch"
            raise FieldError(f"gains.mellinger.{field}",
                             f"the firmware's {fw} is one gain for {axes}, got {a:g} and {b:g}")
    if gains.kd_omega[2] != 0.0:
        raise FieldError("gains.mellinger.kd_omega", f"the firmware has no yaw D term, got {gains.kd_omega[2]:g}",
                         index=2)
    if any(x != TORQUE_PWM_MAX for x in gains.torque_pwm_max):
        raise FieldError("gains.mellinger.torque_pwm_max",
                         f"the firmware's is fixed at {TORQUE_PWM_MAX:g}, got {list(gains.torque_pwm_max)}")
    mel = {}
    for name, (field, idx) in CTRL_MEL_PARAMS.items():
        val = getattr(gains, field)
        mel[name] = float(val if idx is None else val[idx])
    return {"robot_type": vehicle_name,
            "firmware_params": {"stabilizer": {"controller": MELLINGER_CONTROLLER}, "ctrlMel": mel}}


def _pid_params(gains: FirmwarePIDGains) -> dict:
    if gains.battery_v != 0.0:
        raise FieldError("gains.pid.battery_v", "battery compensation is a build option of the firmware "
                         f"(CONFIG_ENABLE_THRUST_BAT_COMPENSATED), not a parameter: export battery_v 0, got "
                         f"{gains.battery_v:g}")
    fixed = FirmwarePIDGains()
    for field in _PID_FIXED:
        if getattr(gains, field) != getattr(fixed, field):
            raise FieldError(f"gains.pid.{field}", f"the firmware fixes it at {list(getattr(fixed, field))} "
                             f"(no parameter holds it), got {list(getattr(gains, field))}")
    att = set(gains.att_filter_hz)
    if len(att) > 1:
        raise FieldError("gains.pid.att_filter_hz", "the firmware's attitude filter is one cutoff (attFiltCut) "
                         f"for roll, pitch and yaw, got {list(gains.att_filter_hz)}")
    rate_on = {hz > 0.0 for hz in gains.rate_filter_hz}
    if len(rate_on) > 1:
        raise FieldError("gains.pid.rate_filter_hz", "the firmware's rate filters have one switch (rateFiltEn): "
                         f"all on or all off, got {list(gains.rate_filter_hz)}")
    groups: dict = {"stabilizer": {"controller": PID_CONTROLLER}}
    for group, names in PID_PARAMS.items():
        groups[group] = {}
        for name, (field, idx) in names.items():
            val = getattr(gains, field)
            groups[group][name] = float(val if idx is None else val[idx])
    for name in ("thrustBase", "thrustMin"):  # PARAM_UINT16
        val = groups["posCtlPid"][name]
        if val != int(val):
            raise FieldError(f"gains.pid.{'thrust_base' if name == 'thrustBase' else 'thrust_min'}",
                             f"the firmware's {name} is a whole number (uint16), got {val!r}")
        groups["posCtlPid"][name] = int(val)
    hz = gains.att_filter_hz[0]
    groups["pid_attitude"]["attFiltEn"] = int(hz > 0.0)
    if hz > 0.0:
        groups["pid_attitude"]["attFiltCut"] = float(hz)
    groups["pid_rate"]["rateFiltEn"] = int(gains.rate_filter_hz[0] > 0.0)
    if gains.rate_filter_hz[0] > 0.0:
        for axis, hz in zip("xyz", gains.rate_filter_hz, strict=True):
            groups["pid_rate"][f"om{axis}FiltCut"] = float(hz)
    return groups


def gains_from_firmware_params(groups: dict, vehicle_name: str = "cf2x_L250") -> MellingerGains | FirmwarePIDGains:
    """The gains a `firmware_params` block (group -> {name: value}, as crazyswarm2's YAML holds it)
    sets on a Crazyflie: the controller its stabilizer.controller selects (1 PID, 2 Mellinger), the
    firmware's defaults for `vehicle_name` where the block sets nothing.

    Raises
    ------
    ValueError
        A FieldError naming the parameter (`<group>.<name>`) the firmware has not, or a controller
        other than 1 and 2.

    Examples
    --------
    >>> from quadsim.model.controllers import FirmwarePIDGains
    >>> g = FirmwarePIDGains(pos_kp=(2.5, 2.5, 2.0))
    >>> gains_from_firmware_params(firmware_params(g)["firmware_params"]) == g
    True
    """
    if not isinstance(groups, dict):
        raise FieldError("firmware_params", f"expected groups of parameters, got {type(groups).__name__}")
    ctrl = groups.get("stabilizer", {}).get("controller", PID_CONTROLLER)
    if ctrl not in (PID_CONTROLLER, MELLINGER_CONTROLLER):
        raise FieldError("stabilizer.controller", f"quadsim reads 1 (PID) or 2 (Mellinger), got {ctrl!r}")
    cls = FirmwarePIDGains if ctrl == PID_CONTROLLER else MellingerGains
    own = REGISTRY[cls.name].own_preset(vehicle_name)
    if own is None:
        raise FieldError("vehicle", f"no firmware defaults for {vehicle_name!r}: choose an identified Crazyflie "
                         f"({', '.join(p.removeprefix('firmware-') for p in REGISTRY[cls.name].presets)})")
    base = cls.preset(own)
    if ctrl == MELLINGER_CONTROLLER:
        known: dict[str, dict[str, tuple[str, int | None]]] = {"ctrlMel": dict(CTRL_MEL_PARAMS)}
        pairs = {v: k for k, v in _PAIRS.items()}
    else:
        known, pairs = PID_PARAMS, {}
    vals = {f.name: getattr(base, f.name) for f in dataclasses.fields(base)}
    vals = {k: list(v) if isinstance(v, tuple) else v for k, v in vals.items()}
    for group, entries in groups.items():
        if group == "stabilizer":
            continue
        for name, value in (entries or {}).items():
            where = f"{group}.{name}"
            if group == "pid_attitude" and name in ("attFiltEn", "attFiltCut", "yawMaxDelta"):
                continue
            if group == "pid_rate" and (name == "rateFiltEn" or name.endswith("FiltCut")):
                continue
            if group not in known or name not in known[group]:
                raise FieldError(where, f"not a parameter of the {cls.name} controller quadsim knows")
            field, idx = known[group][name]
            if idx is None:
                vals[field] = float(value)
            else:
                vals[field][idx] = float(value)
                if name in pairs:  # the firmware's one gain for x and y (roll and pitch)
                    vals[field][1] = float(value)
    if ctrl == PID_CONTROLLER:
        att, rate = groups.get("pid_attitude", {}) or {}, groups.get("pid_rate", {}) or {}
        if "attFiltEn" in att:
            vals["att_filter_hz"] = [float(att.get("attFiltCut", 15.0)) if int(att["attFiltEn"]) else 0.0] * 3
        if "rateFiltEn" in rate:
            vals["rate_filter_hz"] = [float(rate.get(f"om{a}FiltCut", 30.0)) if int(rate["rateFiltEn"]) else 0.0
                                      for a in "xyz"]
    kw: dict[str, Any] = {k: tuple(v) if isinstance(v, list) else v for k, v in vals.items()}
    return cls(**kw)


def read_crazyswarm2_yaml(text: str, vehicle_name: str = "cf2x_L250") -> MellingerGains | FirmwarePIDGains:
    """The gains a crazyswarm2 crazyflies.yaml sets for robots of type `vehicle_name`: its `all:`
    firmware_params, then its `robot_types: <vehicle_name>:` ones (as crazyswarm2 applies them).
    Needs PyYAML (installed with the sweep extra).

    Raises
    ------
    ValueError
        A FieldError naming the file's part that cannot be read.
    """
    try:
        import yaml  # type: ignore[import-untyped]
    except ImportError:  # pragma: no cover - PyYAML comes with dask
        raise FieldError("firmware_params", "reading crazyswarm2 YAML needs PyYAML (pip install pyyaml)") from None
    try:
        doc = yaml.safe_load(text) or {}
    except yaml.YAMLError as exc:
        raise FieldError("firmware_params", f"not YAML: {str(exc).splitlines()[0]}") from None
    merged: dict = {}
    for part in ((doc.get("all") or {}).get("firmware_params") or {},
                 (((doc.get("robot_types") or {}).get(vehicle_name) or {}).get("firmware_params") or {})):
        for group, entries in part.items():
            merged.setdefault(group, {}).update(entries or {})
    if not merged:
        raise FieldError("firmware_params", "the file sets no firmware_params under all: or robot_types")
    return gains_from_firmware_params(merged, vehicle_name)


def _yaml_number(x) -> str:
    """A float YAML 1.1 (PyYAML, ROS 2) reads back as the same float: repr with a '.' in the mantissa."""
    if isinstance(x, int):
        return str(x)
    text = repr(float(x))
    mant, _, exp = text.partition("e")
    if "." not in mant:
        mant += ".0"
    return mant + ("e" + exp if exp else "")


def crazyswarm2_yaml(params: dict) -> str:
    """The `firmware_params` block of a crazyswarm2 crazyflies.yaml (fileversion 3): under `all:`,
    or under `robot_types: <type>:` when the parameters name a robot type; merge it into the
    file (crazyswarm2 applies all, then robot_types, then robots).

    Examples
    --------
    >>> from quadsim.model.controllers import MellingerGains
    >>> print(crazyswarm2_yaml(firmware_params(MellingerGains())).splitlines()[5:9])
    ['all:', '  firmware_params:', '    stabilizer:', '      controller: 2  # Mellinger']
    """
    robot_type, groups = params.get("robot_type"), params["firmware_params"]
    pid = groups.get("stabilizer", {}).get("controller") == PID_CONTROLLER
    if pid:
        lines = ["# Crazyflie firmware parameters for the PID cascade (written by quadsim).",
                 "# Merge into crazyswarm2's crazyflie/config/crazyflies.yaml. pid_rate: PWM per deg/s; pid_attitude:",
                 "# deg/s per deg; velCtlPid: deg (x, y) or PWM/1000 (z) per m/s; posCtlPid: m/s per m; thrust in PWM.",
                 "fileversion: 3", ""]
    else:
        lines = ["# Crazyflie firmware parameters for the Mellinger controller (written by quadsim).",
                 "# Merge into crazyswarm2's crazyflie/config/crazyflies.yaml. PWM-scaled: massThrust [PWM/N],",
                 "# kR_* [PWM], kw_* [PWM·s/rad], ki_m_* [PWM/s], kd_omega_rp [PWM·s²/rad]; kp/kd/ki act in newtons.",
                 "fileversion: 3", ""]
    if robot_type is None:
        lines.append("all:")
        indent = "  "
    else:
        lines += ["robot_types:", f"  {robot_type}:"]
        indent = "    "
    lines.append(f"{indent}firmware_params:")
    for group, entries in groups.items():
        lines.append(f"{indent}  {group}:")
        for name, value in entries.items():
            note = ("  # PID" if pid else "  # Mellinger") if (group, name) == ("stabilizer", "controller") else ""
            lines.append(f"{indent}    {name}: {_yaml_number(value)}{note}")
    return "\n".join(lines) + "\n"


def cflib_script(params: dict) -> str:
    """A Python script that connects to a Crazyflie with cflib (URI from the command line, else
    radio://0/80/2M/E7E7E7E7E7) and sets every parameter: the gains first, then
    stabilizer.controller (the controller switches with its gains in place).

    Examples
    --------
    >>> from quadsim.model.controllers import MellingerGains
    >>> text = cflib_script(firmware_params(MellingerGains()))
    >>> '("ctrlMel.kp_xy", 0.4)' in text and "cf.param.set_value(name, value)" in text
    True
    """
    groups = params["firmware_params"]
    ordered = [(g, n, v) for g, entries in groups.items() if g != "stabilizer" for n, v in entries.items()]
    ordered += [("stabilizer", n, v) for n, v in groups.get("stabilizer", {}).items()]
    names = ",\n".join(f'    ("{g}.{n}", {v!r})' for g, n, v in ordered)
    pid = groups.get("stabilizer", {}).get("controller") == PID_CONTROLLER
    which = "PID cascade" if pid else "Mellinger controller"
    return f'''"""Set the {which}'s gains on a Crazyflie (written by quadsim).

Usage: python {{this file}} [URI]   (needs cflib: pip install cflib)
Each value is set with cf.param.set_value, the controller switch last; the script waits for the
Crazyflie to confirm every write (its parameter update callback) before it disconnects.
"""

import sys
import threading
import time

import cflib.crtp
from cflib.crazyflie import Crazyflie
from cflib.crazyflie.syncCrazyflie import SyncCrazyflie

URI = sys.argv[1] if len(sys.argv) > 1 else "radio://0/80/2M/E7E7E7E7E7"
PARAMS = [
{names},
]


def main():
    cflib.crtp.init_drivers()
    confirmed, lock = set(), threading.Lock()

    def updated(name, value):
        with lock:
            confirmed.add(name)

    with SyncCrazyflie(URI, cf=Crazyflie(rw_cache="./cache")) as scf:
        cf = scf.cf
        cf.param.get_value(PARAMS[0][0])  # blocks until the values are downloaded: no stale confirmation
        cf.param.add_update_callback(cb=updated)
        for name, value in PARAMS:
            cf.param.set_value(name, value)
        deadline = time.monotonic() + 10.0
        while time.monotonic() < deadline:
            with lock:
                if all(name in confirmed for name, _ in PARAMS):
                    break
            time.sleep(0.05)
    missing = [name for name, _ in PARAMS if name not in confirmed]
    print(f"set {{len(PARAMS) - len(missing)}} of {{len(PARAMS)}} parameters on {{URI}}"
          + (f"; not confirmed: {{', '.join(missing)}}" if missing else ""))
    return 1 if missing else 0


if __name__ == "__main__":
    sys.exit(main())
'''
