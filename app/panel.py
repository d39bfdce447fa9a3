"""The controls of a tab: the Controller, Trajectory and World folders, read into one immutable
`quadsim.Scenario` (docs/internals.md §4.3).

The panel never simulates. Every input of its folders calls `on_change()` (the tab hands the
scenario to its worker); `scenario()` reads the folders and raises `ValueError` naming the bad
field. Bulk updates (presets, a loaded gains file or run) are made under `muted()` and end in one
`on_change()`. The folders (app/controller.py, app/trajectory.py, app/world.py: Vehicle and
Disturbances) build their widgets
from the library's metadata and share the panel's lock and mute: one re-entrant lock is held while
gains are written (`set_gains`, a load) and while the widgets are read (`scenario()`), so a read on
another callback thread never sees half a load.

`limits` (widget uuid → (lo, hi)) gathers every folder's app limits for the input guard
(app/guard.py); the folders check them again when read (APP limits: a 1e6 s duration would take
gigabytes to simulate and draw).

The vehicle is the World tab's choice (`VehicleFolder`: a catalogue entry, or a loaded custom
vehicle); the plant errors apply to it (`Vehicle.with_errors`). A controller flies at its own loop
rates when its registry entry names them (`ControllerSpec.rates_hz`: the Mellinger at the
firmware's 500 Hz; the app has no rate controls), else at the default ones (`config_for`). A law
that refuses the vehicle (the Mellinger on the report's Crazyflie) is named with what to do. When the
vehicle changes, a controller's gains that are an unedited preset follow to the vehicle's own preset
(`firmware-<vehicle>`), and the controller folder says so.
"""

from __future__ import annotations

import contextlib
import threading
from collections.abc import Callable

from quadsim import Scenario, SimConfig, Vehicle
from quadsim.model.controllers import REGISTRY
from quadsim.model.vehicles import VEHICLES
from quadsim_app.controller import ControllerFolder
from quadsim_app.gain_widgets import check_gains
from quadsim_app.history import Controls
from quadsim_app.trajectory import TrajectoryFolder
from quadsim_app.widgets import Mute
from quadsim_app.world import VehicleFolder, WorldFolder


def config_for(gains) -> SimConfig:
    """The simulation settings the app flies `gains` with: the controller's own loop rates
    (`ControllerSpec.rates_hz`, outer and inner) if it has them, else the defaults."""
    spec = REGISTRY.get(getattr(gains, "name", None))
    rates = None if spec is None else spec.rates_hz
    return SimConfig() if rates is None else SimConfig(outer_rate_hz=rates[0], inner_rate_hz=rates[1])


def vehicles_flown_by(controller: str) -> list[str]:
    """The catalogue vehicles controller `controller` can fly (`ControllerSpec.flies`)."""
    spec = REGISTRY[controller]
    return [n for n in VEHICLES if spec.flies(VEHICLES.entry(n).vehicle)]


def refusal_hint(controller: str) -> str:
    """What to do when the controller refuses the chosen vehicle."""
    return f"→ choose a Crazyflie in World → Vehicle ({', '.join(vehicles_flown_by(controller))})"


def plant_errors(sc: Scenario) -> dict:
    """{mass_pct, inertia_pct} of a scenario's plant against the controller's model (0 without one)."""
    believed = sc.controller_vehicle
    if believed is None:
        return {"mass_pct": 0.0, "inertia_pct": 0.0}
    return {"mass_pct": round(100.0 * (sc.vehicle.mass_kg / believed.mass_kg - 1.0), 9),
            "inertia_pct": round(100.0 * (sc.vehicle.inertia_kgm2[0] / believed.inertia_kgm2[0] - 1.0), 9)}


class Panel:
    """The control folders of one tab (added through `gui`, a `client.gui`) → `Scenario`.

    on_change(): the scenario may have changed (the tab reruns). on_reject(field, text): a typed
    value was refused (the tab names it in its error line; nothing changes). on_shape(): the
    selected trajectory or the waypoint list changed (the tab redraws the waypoint handles); called
    before the on_change() of the same change. world_container: where the World folder goes (a tab;
    default: beside the others)."""

    def __init__(self, gui, *, on_change: Callable[[], None], order: float = 10.0,
                 on_reject: Callable[[str, str], None] | None = None,
                 on_shape: Callable[[], None] | None = None, world_container=None):
        self._on_change = on_change
        self._mute = Mute()
        self._lock = threading.RLock()
        shared = {"lock": self._lock, "mute": self._mute}
        self.trajectory = TrajectoryFolder(gui, changed=self._changed, shape_changed=on_shape, rejected=on_reject,
                                           order=order + 1, **shared)
        with world_container if world_container is not None else contextlib.nullcontext():
            self.vehicle_folder = VehicleFolder(gui, changed=self._vehicle_changed, order=order + 1.5)
            self.world = WorldFolder(gui, changed=self._changed, mute=self._mute, order=order + 2,
                                     expand_by_default=world_container is not None)
        self.controller = ControllerFolder(gui, changed=self._changed, rejected=on_reject, vehicle=self.vehicle,
                                           order=order, **shared)
        self.controller.vehicle_name = self.vehicle_folder.name
        self.limits: dict[str, tuple] = {**self.trajectory.limits, **self.world.limits, **self.controller.limits}

    def muted(self) -> Mute:
        """`with panel.muted():` — widget writes inside, on this thread, do not call on_change (the
        caller calls it once afterwards)."""
        return self._mute

    def _changed(self) -> None:
        if not self._mute.active:
            self._on_change()

    @property
    def vehicle(self) -> Vehicle:
        """The chosen vehicle (nominal: the controller's model of it)."""
        return self.vehicle_folder.vehicle()

    def _vehicle_changed(self) -> None:
        """The vehicle choice changed: the controller folder follows (the LQR's rescale, the preset
        names); unless muted (a restore or a load writes the gains itself), gains that are an
        unedited preset switch to the vehicle's own preset; then one rerun."""
        with self._lock:
            self.controller.vehicle, self.controller.vehicle_name = self.vehicle, self.vehicle_folder.name
            if not self._mute.active:
                self.controller.follow_vehicle()
        self._changed()
    # ---- reading ---------------------------------------------------------------------------------

    def scenario(self) -> Scenario:
        """The Scenario the widgets describe (ValueError naming the bad field otherwise)."""
        with self._lock:
            traj = self.trajectory.trajectory()
            gains = self.controller.gains()
            start, stop = self.trajectory.endpoints()
            disturbance = self.world.disturbance()
            plant, model = self.world.vehicles(self.vehicle)
        try:
            return Scenario(trajectory=traj, gains=gains, vehicle=plant, controller_vehicle=model, start_m=start,
                            stop_m=stop, disturbance=disturbance, config=config_for(gains))
        except ValueError as exc:
            spec = REGISTRY.get(gains.name)
            if spec is not None and not spec.flies(model or plant):  # the law refuses the vehicle: say what to do
                raise ValueError(f"{exc}\n{refusal_hint(gains.name)}") from None
            raise

    def read(self) -> tuple[Scenario, Controls]:
        """(the scenario, the snapshot of the controls that restores it: `restore`), read under one
        hold of the lock (ValueError naming the bad field, as `scenario()`)."""
        with self._lock:
            sc = self.scenario()
            ctl, world = self.controller, self.world
            gains = {}
            for name in ctl.controllers:
                try:
                    gains[name] = ctl.gains_of(name)
                except ValueError:  # an unselected folder holding no valid gains: not restored
                    pass
            gains[sc.gains.name] = sc.gains
            controls = Controls(scenario=sc, gains=gains, links={name: ctl.links(name) for name in ctl.controllers},
                                world_preset=world.preset.value,
                                errors={"mass_pct": world.mass_error.value, "inertia_pct": world.inertia_error.value},
                                preset=ctl.preset_name(sc.gains.name), world=world.name,
                                vehicle=self.vehicle, vehicle_name=self.vehicle_folder.name)
        return sc, controls

    def restore(self, controls: Controls) -> None:
        """Set every control back to a snapshot (`read`) and rerun once: the scenario read
        afterwards equals controls.scenario. ValueError naming the field if it cannot be shown
        (a controller registered after this tab was built)."""
        sc = controls.scenario
        if sc.gains.name not in self.controller.controllers:
            raise ValueError(f"scenario.gains: {sc.gains.name!r} was registered after this tab was built")
        shape = self.trajectory.shape_key()
        with self._lock:
            with self._mute:
                self.vehicle_folder.select(controls.vehicle)
                self.trajectory.show(sc.trajectory)
                self.trajectory.show_start_stop(sc)
                self.world.restore(sc.disturbance, controls.errors, controls.world_preset)
                for name, gains in controls.gains.items():
                    if name != sc.gains.name and name in self.controller.controllers:
                        self.controller.set_gains(gains, notify=False, links=controls.links.get(name), select=False)
            self.controller.set_gains(sc.gains, notify=False, links=controls.links.get(sc.gains.name))
        self._after_load(shape)

    # ---- loading ---------------------------------------------------------------------------------

    def load_gains(self, gains, name: str = "file", trajectory=None, disturbance=None) -> None:
        """A loaded gains file: shown, rerun, and what "Revert to loaded file" returns to. With a
        trajectory or a disturbance (the file's [trajectory] and [disturbance] tables) those are
        shown too; ValueError naming the table if the panel cannot show it (nothing changes then)."""
        check_gains(gains)
        if trajectory is not None:
            self.trajectory.check(trajectory, "scenario.trajectory")
        if disturbance is not None:
            self.world.check(disturbance, "disturbance")
        shape = self.trajectory.shape_key()
        with self._lock:
            with self._mute:
                if trajectory is not None:
                    self.trajectory.show(trajectory)
                if disturbance is not None:
                    self.world.show_loaded(disturbance)
            self.controller.register_load(gains, name)
            self.controller.set_gains(gains, notify=False)
        self._after_load(shape)

    def load_scenario(self, sc: Scenario, name: str = "file") -> None:
        """Show a whole scenario (an exported summary.json): vehicle (its catalogue entry, else
        "custom"), trajectory, its parameters, start/stop and gains, then rerun once. ValueError
        naming the field if the app cannot show it exactly (plant errors other than mass and
        inertia, other rates or limits than the controller's)."""
        errors = plant_errors(sc)
        believed = sc.controller_vehicle
        nominal = sc.design_vehicle
        if believed is not None and sc.vehicle != nominal.with_errors(**errors):
            raise ValueError("scenario.vehicle: the app sets the plant's mass and inertia errors only; fly this "
                             "plant with `quadsim run --scenario`")
        if sc.config != config_for(sc.gains):
            raise ValueError("scenario.config: the app uses the controller's rates and the default limits; fly this "
                             "configuration with `quadsim run --scenario`")
        for f in ("initial_euler_rad", "initial_velocity_mps"):
            if getattr(sc, f) is not None:
                raise ValueError(f"scenario.{f}: the app starts level and at rest; fly this initial state with "
                                 "`quadsim run --scenario`")
        self.trajectory.check(sc.trajectory, "scenario.trajectory")
        check_gains(sc.gains)
        if sc.gains.name not in self.controller.controllers:
            raise ValueError(f"scenario.gains: {sc.gains.name!r} was registered after this tab was built")
        self.world.check(sc.disturbance, "scenario.disturbance")
        self.trajectory.start_stop_of(sc)
        shape = self.trajectory.shape_key()
        with self._lock:
            with self._mute:
                self.vehicle_folder.select(nominal)
                self.trajectory.show(sc.trajectory)
                self.trajectory.show_start_stop(sc)
                self.world.show_loaded(sc.disturbance, errors)
            self.controller.register_load(sc.gains, name)
            self.controller.set_gains(sc.gains, notify=False)
        self._after_load(shape)

    def _after_load(self, shape: tuple) -> None:
        """One shape change (if the load moved the waypoint handles) and one rerun."""
        if self.trajectory.shape_key() != shape:
            self.trajectory.report_shape()
        self._changed()
