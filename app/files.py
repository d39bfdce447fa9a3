"""The Gains file and Export folders of a tab: save and load gains (or a whole exported run) and
export the drawn run.

"Save gains" downloads the selected controller's gains as the TOML file `quadsim run --gains`
reads, with the minimum-snap trajectory (its waypoints) as its [trajectory] table. "Load gains or
run" takes such a file (its [trajectory] and [disturbance] tables are shown too) or an exported
summary.json (the whole run); every error in it is listed under the Load button and in the tab's
error line. "Export run"
asks the browser for a 1920×1080 render of the 3D view, writes `export_run`'s files into
`exports_root/<timestamp>/` and offers them as a zip download. "Crazyflie firmware" offers the
Mellinger's or the firmware PID's gains as the firmware's parameters (`quadsim.files.firmware`): the
`firmware_params` block of a crazyswarm2 crazyflies.yaml and a cflib script that sets them, both
named after the chosen vehicle; for another controller the buttons are disabled (`follow_controller`).
Downloads use `save_immediately` (one click, no notification).
"""

from __future__ import annotations

import html
import logging
from collections.abc import Callable
from pathlib import Path

from quadsim.files import gains_file_from_toml, scenario_from_json
from quadsim.files.firmware import cflib_script, crazyswarm2_yaml, firmware_params
from quadsim.model.controllers import label_of
from quadsim_app.export import ExportResult, export_run, gains_text, new_export_dir, render_scene
from quadsim_app.plots import fmt_point

log = logging.getLogger(__name__)

EXPORT_SIZE_PX = (1920, 1080)  # scene.png (width, height), whatever the browser's canvas size
FIRMWARE_CONTROLLERS = ("mellinger", "pid")  # the controllers the firmware downloads are for
FIRMWARE_NOTE = ("<small>for the Mellinger or the Firmware PID controller (choose one in Tune → "
                 "Controller)</small>")
FIRMWARE_ON_NOTE = "<small>the gains of the Tune tab, for the vehicle of World → Vehicle</small>"


class FilesFolder:
    """The Gains file (TOML) and Export folders under `gui` (module docstring). Readers: gains()
    (the selected controller's), saved_trajectory() (the trajectory a gains file carries, or None),
    drawn() → (the drawn run or None, its ghost or None). Writers: load_gains(gains, name,
    trajectory=, disturbance=) and load_scenario(scenario, name) (ValueError naming what they
    cannot show). show_error(text) names a problem in the tab's error line. firmware() → (the
    selected controller's gains, the chosen vehicle's name) for the firmware downloads."""

    def __init__(self, gui, *, client, gains: Callable[[], object], saved_trajectory: Callable[[], object],
                 load_gains: Callable[..., None], load_scenario: Callable[..., None],
                 drawn: Callable[[], tuple], show_error: Callable[[str], None],
                 exports_root: Path, render_timeout_s: float = 10.0, order: float = 20.0,
                 firmware: Callable[[], tuple] | None = None):
        self._client = client
        self._gains, self._saved_trajectory, self._drawn = gains, saved_trajectory, drawn
        self._load_gains, self._load_scenario, self._show_error = load_gains, load_scenario, show_error
        self._firmware = firmware
        self._firmware_off = True
        self.exports_root = Path(exports_root)
        self.render_timeout_s = render_timeout_s
        self.last_export: ExportResult | None = None
        with gui.add_folder("Gains file (TOML)", order=order):
            self.save_button = gui.add_button("Save gains", hint="download the gains as the TOML file "
                                              "`quadsim run --gains` reads")
            self.load_button = gui.add_upload_button(
                "Load gains or run", mime_type=".toml,.json,text/plain,application/toml,application/json",
                hint="a gains TOML file, or an exported summary.json (the whole run: trajectory, "
                     "start/stop, gains)")
            self.file_md = gui.add_markdown("", visible=False)
        with gui.add_folder("Crazyflie firmware", order=order + 5):
            self.yaml_button = gui.add_button("crazyswarm2 YAML", icon="download", disabled=True,
                                              hint="the Mellinger or PID gains as the firmware_params block "
                                                   "of a crazyswarm2 crazyflies.yaml (robot type: the vehicle)")
            self.cflib_button = gui.add_button("cflib script", icon="download", disabled=True,
                                               hint="a Python script that sets the Mellinger or PID gains "
                                                    "on a Crazyflie with cflib")
            self.firmware_md = gui.add_markdown(FIRMWARE_NOTE)
        with gui.add_folder("Export", order=order + 10):
            self.export_button = gui.add_button("Export run", hint="3D view PNG, plot PNGs, JSON summary, "
                                                "CSV samples and gains → exports folder + zip download")
            self.export_md = gui.add_markdown(f"<small>writes into `{self.exports_root}/<timestamp>/`</small>")
        self.save_button.on_click(self._save)
        self.load_button.on_upload(self._load)
        self.export_button.on_click(lambda _e: self.export())
        self.yaml_button.on_click(lambda _e: self._send_firmware("yaml"))
        self.cflib_button.on_click(lambda _e: self._send_firmware("cflib"))

    # ---- firmware parameters ---------------------------------------------------------------------

    def follow_controller(self, controller: str) -> None:
        """The selected controller: the firmware buttons are for the firmware's controllers only."""
        off = controller not in FIRMWARE_CONTROLLERS or self._firmware is None
        for b in (self.yaml_button, self.cflib_button):
            if b.disabled != off:
                b.disabled = off
        if off != self._firmware_off:  # a note after a download stays until the controller changes
            self._firmware_off = off
            self.firmware_md.content = FIRMWARE_NOTE if off else FIRMWARE_ON_NOTE

    def firmware_file(self, kind: str) -> tuple[str, str]:
        """(file name, text) of a firmware download: kind "yaml" (crazyswarm2) or "cflib" (a script).
        ValueError naming the field for gains the firmware cannot hold."""
        gains, vehicle = self._firmware()
        robot = vehicle if vehicle not in ("report", "custom") else None
        params = firmware_params(gains, robot)
        stem = f"{gains.name}_{vehicle}"
        if kind == "yaml":
            return f"{stem}_crazyflies.yaml", crazyswarm2_yaml(params)
        return f"{stem}_cflib.py", cflib_script(params)

    def _send_firmware(self, kind: str) -> None:
        try:
            name, text = self.firmware_file(kind)
        except ValueError as exc:
            self._show_error(f"cannot write the firmware parameters: {exc}")
            return
        self._client.send_file_download(name, text.encode("utf-8"), save_immediately=True)
        self.firmware_md.content = f'<small style="color:#2e7d32">Offered {html.escape(name)}.</small>'

    # ---- gains files -----------------------------------------------------------------------------

    def gains_file(self) -> tuple[str, str]:
        """(file name, TOML text) of "Save gains": the selected controller's gains and, for the
        minimum-snap trajectory, the trajectory (its waypoints) as the [trajectory] table."""
        gains = self._gains()
        return f"quadsim_{gains.name}_gains.toml", gains_text(gains, self._saved_trajectory())

    def _save(self, _e=None) -> None:
        try:
            name, text = self.gains_file()
        except ValueError as exc:
            self._show_error(f"cannot save gains: {exc}")
            return
        self._client.send_file_download(name, text.encode("utf-8"), save_immediately=True)

    def _note(self, text: str) -> None:
        self.file_md.content = f'<small style="color:#2e7d32">{html.escape(text)}</small>'
        self.file_md.visible = True

    def _load(self, event) -> None:
        """A gains TOML file or an exported run (summary.json): every error in it is listed."""
        f = event.target.value
        name = f.name or "file"
        try:
            try:
                text = f.content.decode("utf-8")
            except UnicodeDecodeError:
                raise ValueError("file: not UTF-8 text") from None
            if name.lower().endswith(".json") or text.lstrip().startswith("{"):
                scenario = scenario_from_json(text, source=name)
                self._load_scenario(scenario, name)
                title = getattr(scenario.trajectory, "title", "") or scenario.trajectory.name
                what = (f"the run: {label_of(scenario.gains.name)}, {title}, "
                        f"start {fmt_point(scenario.start)} → goal {fmt_point(scenario.stop)}")
            else:
                gf = gains_file_from_toml(text)
                self._load_gains(gf.gains, name, trajectory=gf.trajectory, disturbance=gf.disturbance)
                parts = [f"{label_of(gf.gains.name)} gains"]
                if gf.trajectory is not None:
                    parts.append(f"the {getattr(gf.trajectory, 'title', '') or gf.trajectory.name} trajectory")
                if gf.disturbance is not None:
                    parts.append("the world of its [disturbance] table")
                what = parts[0] if len(parts) == 1 else ", ".join(parts[:-1]) + " and " + parts[-1]
        except Exception as exc:  # ValueError naming the fields; anything else must not go unseen either
            if not isinstance(exc, ValueError):
                log.warning("loading %s failed: %s: %s", name, type(exc).__name__, exc)
            errors = getattr(exc, "errors", None) or [str(exc) if isinstance(exc, ValueError)
                                                       else f"{type(exc).__name__}: {exc}"]
            head = f"could not load {name}: " + (f"{len(errors)} errors" if len(errors) > 1 else errors[0])
            text = "\n".join([head, *(f"• {e}" for e in errors)] if len(errors) > 1 else [head])
            self._show_error(text)
            # ... and under the Load button, where the file was given
            body = "<br/>".join(html.escape(line) for line in text.splitlines())
            self.file_md.content = f'<small style="color:#c62828">{body}</small>'
            self.file_md.visible = True
            return
        self._note(f"Loaded {what} from {name}.")

    # ---- export ----------------------------------------------------------------------------------

    def export(self) -> ExportResult | None:
        """Export the drawn run (None: there is none, or writing failed; the folder says why)."""
        result, previous = self._drawn()
        if result is None:
            self.export_md.content = "Nothing to export: the controls describe no valid run yet."
            return None
        self.export_button.disabled = True
        self.export_md.content = "Exporting…"
        try:
            warnings = []
            png = None
            try:
                png = render_scene(self._client, result, previous, size=EXPORT_SIZE_PX, timeout=self.render_timeout_s)
            except Exception as exc:
                warnings.append(f"3D view not captured ({type(exc).__name__}: {exc})")
            if png is not None and self._drawn()[0] is not result:
                warnings.append("a newer run was drawn while the 3D view rendered: scene.png may show it, the "
                                "other files are the run that was on screen when Export was clicked")
            try:
                folder = new_export_dir(self.exports_root)
                res = export_run(result, folder, scene_png=png, previous=previous)
            except (OSError, ValueError) as exc:
                self.export_md.content = f"Export failed: {exc}"
                return None
            res.warnings[:0] = warnings
            self._client.send_file_download(f"quadsim_export_{folder.name}.zip", res.zip_bytes(),
                                            save_immediately=True)
            names = ", ".join(p.name for p in res.files)
            warn = "".join(f"\n\nWarning: {w}" for w in res.warnings)
            self.export_md.content = f"Saved to `{folder}`: {names}. Zip download offered.{warn}"
            self.last_export = res
            return res
        finally:
            self.export_button.disabled = False

