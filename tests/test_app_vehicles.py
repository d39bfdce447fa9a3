"""The vehicles in the app, driven headlessly (headless.HeadlessClient (tests/headless.py) tabs on an in-process
server): the World tab's vehicle choice (plant errors, the history's restore, loading a scenario),
the Mellinger controller (refused on the report's vehicle with what to do, flown at the firmware's
rates, its presets following the vehicle), the Result's line on gains fragile on the vehicle, the
real-Crazyflies table and the firmware downloads."""

from __future__ import annotations

import math

import pytest
from apphelpers import wait_for

import quadsim
from quadsim import Vehicle
from quadsim.model.controllers import REGISTRY
from quadsim.model.vehicles import VEHICLES
from quadsim_app.crazyflies import IDENTIFIED, crazyflie_plan
from quadsim_app.gain_widgets import controller_label
from quadsim_app.panel import config_for
from quadsim_app.world import CUSTOM_VEHICLE, vehicle_option


def settle(s) -> None:
    assert s.worker.wait_idle(600), "the worker did not become idle"  # a new variant may compile first


def choose(s, name: str) -> None:
    s.panel.vehicle_folder.dropdown.value = vehicle_option(name)
    settle(s)


def mellinger(s) -> None:
    s.panel.controller.dropdown.value = "Mellinger"
    settle(s)


def analysed(s):
    """The analysis of the drawn scenario, once the Analysis folder has shown it."""
    return wait_for(lambda: s.analysis.worker.wait_idle(1) and s.shown is not None
                    and s.analysis.cached(s.shown.scenario), 60.0, "the analysis")


# ---- the vehicle choice ----------------------------------------------------------------------------


def test_the_vehicle_dropdown_offers_the_catalogue_and_refly(tab):
    _, s = tab
    vf = s.panel.vehicle_folder
    assert tuple(vf.dropdown.options) == tuple(vehicle_option(n) for n in VEHICLES)
    assert vf.name == "report" and s.shown.scenario.vehicle == Vehicle()
    assert VEHICLES["report"].title in vf.dropdown.value
    assert "instant motors" in vf.note.content and "Source:" in vf.note.content
    choose(s, "cf2x_L250")
    assert s.shown.scenario.vehicle == Vehicle.preset("cf2x_L250") and s.shown.scenario.controller_vehicle is None
    assert vf.folder.label == "Vehicle: cf2x_L250"
    assert "drone-models" in vf.note.content  # the source, under the dropdown
    # no motor-lag control in the app: the identified rotors' own dynamics are named instead
    assert "identified rotors: their own dynamics, τ ≈ 120 ms at hover" in vf.note.content


def test_the_plant_errors_apply_to_an_identified_vehicle(tab):
    _, s = tab
    choose(s, "cf2x_T350")
    s.panel.world.mass_error.value = 10.0
    s.panel.world.inertia_error.value = -5.0
    settle(s)
    nominal = Vehicle.preset("cf2x_T350")
    sc = s.shown.scenario
    assert sc.vehicle == nominal.with_errors(mass_pct=10.0, inertia_pct=-5.0) and sc.controller_vehicle == nominal
    assert "cf2x_T350" in s.history.current.label()


def test_restoring_an_entry_with_a_vehicle_reproduces_its_mse(tab):
    _, s = tab
    choose(s, "cf2x_P250")
    s.panel.controller.dropdown.value = "SE(3)"
    s.panel.world.mass_error.value = 5.0
    settle(s)
    target = s.history.current
    assert target.controls.vehicle_name == "cf2x_P250" and target.controls.vehicle == Vehicle.preset("cf2x_P250")
    choose(s, "report")
    s.panel.world.mass_error.value = 0.0
    settle(s)
    assert s.shown.scenario.vehicle == Vehicle()
    assert s.restore(target.n)
    settle(s)
    assert s.panel.vehicle_folder.name == "cf2x_P250"
    assert s.shown.scenario == target.result.scenario
    assert s.shown.metrics.mse_m2 == target.mse
    assert "as recorded" in s.history_folder.note.content


def test_a_loaded_scenario_selects_its_vehicle_or_custom(tab):
    _, s = tab
    t350 = Vehicle.preset("cf2x_T350")
    s.panel.load_scenario(quadsim.Scenario(vehicle=t350.with_errors(mass_pct=3.0), controller_vehicle=t350))
    settle(s)
    assert s.panel.vehicle_folder.name == "cf2x_T350" and s.panel.world.mass_error.value == 3.0
    assert s.shown.scenario.vehicle == t350.with_errors(mass_pct=3.0)
    custom = Vehicle(mass_kg=0.031)
    s.panel.load_scenario(quadsim.Scenario(vehicle=custom), name="custom.json")
    settle(s)
    vf = s.panel.vehicle_folder
    assert vf.dropdown.value == CUSTOM_VEHICLE and vf.folder.label == "Vehicle: custom"
    assert s.shown.scenario.vehicle == custom and s.error is None
    entry = s.history.current
    choose(s, "report")
    assert s.restore(entry.n)  # the custom vehicle comes back from the history too
    settle(s)
    assert s.shown.scenario.vehicle == custom and s.shown.metrics.mse_m2 == entry.mse
    # the Mellinger at the firmware's rates loads; other rates are refused by name
    mel = quadsim.Scenario(vehicle=Vehicle.preset("cf2x_L250"), gains=REGISTRY["mellinger"].preset(),
                           config=config_for(REGISTRY["mellinger"].preset()))
    s.panel.load_scenario(mel)
    settle(s)
    assert s.shown.scenario == mel
    with pytest.raises(ValueError, match="scenario.config"):
        s.panel.load_scenario(mel.with_(config=quadsim.SimConfig()))


# ---- the Mellinger ---------------------------------------------------------------------------------


def test_the_mellinger_is_refused_on_the_report_vehicle_and_flies_a_crazyflie_at_500_hz(tab):
    _, s = tab
    mellinger(s)
    assert s.shown is None and s.error is not None
    assert s.error.startswith("vehicle: the Mellinger controller needs an identified Crazyflie")
    assert "choose a Crazyflie in World → Vehicle (cf2x_L250, cf2x_P250, cf2x_T350, cf21B_500)" in s.error
    assert s.error_md.visible and "World → Vehicle" in s.error_md.content
    choose(s, "cf2x_L250")
    assert s.error is None and s.shown.scenario.gains.name == "mellinger"
    rates = REGISTRY["mellinger"].rates_hz
    cfg = s.shown.scenario.config
    assert cfg.inner_rate_hz == 500 and (cfg.outer_rate_hz, cfg.inner_rate_hz) == rates
    assert s.shown.status == "reached_goal"
    s.panel.controller.dropdown.value = "PD"
    settle(s)
    assert s.shown.scenario.config == quadsim.SimConfig()  # the others at the default rates


def test_mellinger_preset_gains_follow_the_vehicle_and_edited_ones_stay(tab):
    _, s = tab
    choose(s, "cf2x_L250")
    mellinger(s)
    cw = s.panel.controller["mellinger"]
    spec = REGISTRY["mellinger"]
    choose(s, "cf2x_T350")
    assert s.shown.scenario.gains == spec.preset("firmware-cf2x_T350")
    assert cw.folder.label == "Mellinger gains: firmware-cf2x_T350"
    assert cw.note.visible and "firmware-cf2x_T350" in cw.note.content
    choose(s, "cf2x_P250")  # its preset equals the L250's: named after the vehicle
    assert s.shown.scenario.gains == spec.preset("firmware-cf2x_P250")
    assert cw.folder.label == "Mellinger gains: firmware-cf2x_P250"
    cw.sliders[("kp", 2)].value = 1.5  # edited: it stays on another vehicle
    settle(s)
    assert cw.folder.label == "Mellinger gains: modified" and not cw.note.visible
    edited = s.shown.scenario.gains
    choose(s, "cf21B_500")
    assert s.shown.scenario.gains == edited


# ---- fragile gains ---------------------------------------------------------------------------------


def test_the_result_names_gains_fragile_on_the_vehicle(tab):
    _, s = tab
    analysed(s)
    assert not s.fragile_md.visible  # the report's PD on the report's vehicle
    choose(s, "cf2x_L250")
    assert s.shown.status == "diverged"
    a = analysed(s)
    assert not a.stable and a.pole_re_per_s > 0
    wait_for(lambda: s.fragile_md.visible, 10.0, "the fragile-gains line")
    text = s.fragile_md.content
    assert f"⚠ on cf2x_L250: the closed loop is unstable (it grows at {a.pole_re_per_s:+.2g} 1/s" in text
    assert "these gains will not fly this vehicle" in text
    choose(s, "report")  # analysed before: the line goes at once
    assert not s.fragile_md.visible
    choose(s, "cf2x_L250")
    assert s.fragile_md.visible  # cached: at once with the run
    mellinger(s)  # no linear analysis: no line
    wait_for(lambda: s.analysis.worker.wait_idle(1) and "not available" in s.analysis.folder.label, 30.0,
             "the analysis' refusal")
    assert not s.fragile_md.visible
    s.panel.controller.dropdown.value = controller_label(REGISTRY["pid"])  # the firmware PID: its discrete loops
    settle(s)
    a = analysed(s)
    assert a.controller == "pid" and tuple(s.analysis.loop.options) == tuple(a.loops) and "rate_roll" in a.loops
    s.analysis.loop.value = "pos_x"
    wait_for(lambda: "pos_x" in s.analysis.magnitude.title, 10.0, "the pos_x Bode plot")
    w = s.analysis.magnitude.data[0]
    assert w[-1] == pytest.approx(math.pi * 100.0)  # a 100 Hz loop: up to its Nyquist frequency
    assert "as sampled" in s.analysis.poles.title


# ---- the real Crazyflies ---------------------------------------------------------------------------


def test_fly_on_the_real_crazyflies_shows_every_identified_vehicle(tab):
    _, s = tab
    cf = s.crazyflies
    assert cf.fly()
    assert cf.wait_idle(300) and cf.rows is not None and not cf.stale
    assert [r.vehicle for r in cf.rows] == list(IDENTIFIED) == ["cf2x_L250", "cf2x_P250", "cf2x_T350", "cf21B_500",
                                                                "rotorpy_crazyflie"]
    plan = crazyflie_plan(s.shown.scenario)
    for r in cf.rows:
        sc = plan[r.vehicle][0]
        assert sc.gains == s.shown.scenario.gains and sc.trajectory == s.shown.scenario.trajectory
        assert sc.vehicle == Vehicle.preset(r.vehicle)
        m = quadsim.simulate(sc).metrics
        assert r.mse_m2 == m.mse_m2 and r.rotor_limit_fraction == m.rotor_limit_fraction
        assert f"{r.mse_m2:.3e}" in cf.md.content and r.loop is not None
    assert {r.vehicle: r.status for r in cf.rows}["cf2x_L250"] == "diverged"
    assert "worst loop" in cf.md.content and "PD on the real Crazyflies" in cf.md.content
    s.panel.controller["pd"].sliders[("kp_pos", 2)].value = 7.0  # another run: the table is stale
    settle(s)
    assert cf.stale and "Stale" in cf.md.content


def test_the_mellinger_flies_each_crazyflies_preset_unless_edited(tab):
    _, s = tab
    choose(s, "cf2x_L250")
    mellinger(s)
    cf = s.crazyflies
    spec = REGISTRY["mellinger"]
    assert cf.fly() and cf.wait_idle(300)
    rows = {r.vehicle: r for r in cf.rows}
    plan = crazyflie_plan(s.shown.scenario)
    for name in ("cf2x_L250", "cf2x_P250", "cf2x_T350", "cf21B_500"):
        assert plan[name][0].gains == spec.preset_for(Vehicle.preset(name))
        assert plan[name][0].config.inner_rate_hz == 500
        assert rows[name].status != "refused" and rows[name].loop is None  # no linear analysis: "—"
    assert rows["rotorpy_crazyflie"].status == "refused" and "PWM range" in rows["rotorpy_crazyflie"].reason
    s.panel.controller["mellinger"].sliders[("kp", 2)].value = 1.5
    settle(s)
    edited = s.shown.scenario.gains
    assert all(sc.gains == edited for sc, _ in crazyflie_plan(s.shown.scenario).values() if sc is not None)
    # a change while they fly: cancelled, not shown
    assert cf.fly()
    s.panel.controller["mellinger"].sliders[("kp", 2)].value = 1.4
    settle(s)
    assert cf.wait_idle(300)
    assert cf.rows is None or cf.stale


# ---- firmware downloads ----------------------------------------------------------------------------


def test_the_firmware_downloads_are_for_the_firmwares_controllers(tab):
    _, s = tab
    f = s.files
    assert f.yaml_button.disabled and f.cflib_button.disabled
    assert "for the Mellinger or the Firmware PID controller" in f.firmware_md.content
    choose(s, "cf2x_T350")
    mellinger(s)
    assert not f.yaml_button.disabled and not f.cflib_button.disabled
    name, text = f.firmware_file("yaml")
    assert name == "mellinger_cf2x_T350_crazyflies.yaml"
    assert "robot_types:\n  cf2x_T350:" in text and "mass: 0.0325" in text and "controller: 2" in text
    name, text = f.firmware_file("cflib")
    assert name == "mellinger_cf2x_T350_cflib.py" and '("ctrlMel.kp_xy", 0.4)' in text
    f._send_firmware("yaml")
    assert "Offered mellinger_cf2x_T350_crazyflies.yaml" in f.firmware_md.content
    # gains the firmware cannot hold: named in the error line
    cw = s.panel.controller["mellinger"]
    cw.links[0][0].value = False
    cw.sliders[("kp", 1)].value = 0.5
    settle(s)
    f._send_firmware("cflib")
    assert s.error is not None and "gains.mellinger.kp" in s.error
    s.panel.controller.dropdown.value = controller_label(REGISTRY["pid"])  # the PID: its groups, controller 1
    settle(s)
    assert not f.yaml_button.disabled
    name, text = f.firmware_file("yaml")
    assert name == "pid_cf2x_T350_crazyflies.yaml" and "controller: 1  # PID" in text and "thrustBase: 36000" in text
    s.panel.controller.dropdown.value = "PD"
    settle(s)
    assert f.yaml_button.disabled and "for the Mellinger or the Firmware PID" in f.firmware_md.content


def test_fly_all_controllers_flies_each_at_its_own_rates(tab):
    _, s = tab
    choose(s, "cf2x_L250")
    assert s.compare.fly_all() and s.compare.wait_idle(300) and s.compare.fresh
    results = s.compare.comparison.results
    assert list(results) == ["pd", "lqr", "se3", "mellinger", "pid"]
    assert results["mellinger"].scenario.config.inner_rate_hz == 500
    cfg = results["pid"].scenario.config
    assert (cfg.outer_rate_hz, cfg.inner_rate_hz) == (100, 500)
    assert results["pd"].scenario.config == quadsim.SimConfig()


def test_a_stable_loop_with_a_thin_disk_margin_is_called_fragile():
    """SE(3) on the T350: the sampled loop is stable (it flies the diamond), its worst disk margin
    is below DISK_WARN: the line names the loop and what it tolerates; on the report vehicle none."""
    from quadsim.analysis import DISK_WARN, analyze
    from quadsim_app.analysis import fragile_text

    a = analyze(quadsim.Scenario(gains=quadsim.SE3Gains(), vehicle=quadsim.Vehicle.preset("cf2x_T350")))
    m = a.loops[a.worst_loop]
    assert a.stable and m.disk_margin < DISK_WARN
    text = fragile_text(a, "cf2x_T350")
    assert text.startswith(f"⚠ on cf2x_T350: {a.worst_loop} disk margin {m.disk_margin:.2f} (&lt; {DISK_WARN:g}")
    assert fragile_text(analyze(quadsim.Scenario(gains=quadsim.SE3Gains())), "report") == ""
