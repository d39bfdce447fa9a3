"""Export of the shown run: a PNG of the 3D view (rendered by the browser), plot PNGs (matplotlib,
headless), the run's JSON summary, CSV samples and gains TOML, into `<exports>/<timestamp>/`; the session then
offers them as one zip download.

Plot PNGs come from `quadsim.files.figures.save_report_figures`. gains.toml (and the app's "Save gains")
carries the trajectory too when it is data the gains were tuned on (minimum-snap waypoints:
`gains_text`). summary.json is strict JSON: non-finite numbers (a metric without a value, e.g. the
final error of a run that became non-finite) are written as null.
"""

from __future__ import annotations

import io
import json
import time
import zipfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

import quadsim
from quadsim.files import json_safe, write_csv

TRAJECTORIES_SAVED_WITH_GAINS = ("minsnap",)  # trajectories written into gains files ([trajectory] table)


def gains_text(gains, trajectory=None) -> str:
    """The gains file of `gains`; with a [trajectory] table when `trajectory` is one whose shape is
    data (a minimum-snap path: its waypoints), so loading the file flies the same path."""
    keep = trajectory is not None and getattr(trajectory, "name", None) in TRAJECTORIES_SAVED_WITH_GAINS
    return quadsim.files.gains_to_toml(gains, trajectory=trajectory if keep else None)


@dataclass
class ExportResult:
    folder: Path
    files: list[Path] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)

    def zip_bytes(self) -> bytes:
        buf = io.BytesIO()
        with zipfile.ZipFile(buf, "w", compression=zipfile.ZIP_DEFLATED) as zf:
            for p in self.files:
                zf.write(p, arcname=f"{self.folder.name}/{p.name}")
        return buf.getvalue()


def new_export_dir(root: Path) -> Path:
    """A fresh `<root>/<YYYYmmdd-HHMMSS>[-n]/` folder."""
    stamp = time.strftime("%Y%m%d-%H%M%S")
    root = Path(root)
    for n in range(1000):
        folder = root / (stamp if n == 0 else f"{stamp}-{n}")
        try:
            folder.mkdir(parents=True, exist_ok=False)
            return folder
        except FileExistsError:
            continue
    raise ValueError(f"exports: cannot create a new folder under {root}")


def png_bytes(image: np.ndarray) -> bytes:
    """PNG of an (H, W, 3|4) uint8 image; RGBA is composited over white (get_render's PNG has a
    transparent background)."""
    from PIL import Image

    img = np.asarray(image)
    if img.ndim == 3 and img.shape[2] == 4:
        a = img[..., 3:4].astype(np.float32) / 255.0
        img = (img[..., :3].astype(np.float32) * a + 255.0 * (1.0 - a)).round().astype(np.uint8)
    buf = io.BytesIO()
    Image.fromarray(img).save(buf, format="PNG")
    return buf.getvalue()


def export_run(result: quadsim.Result, folder: Path, *, scene_png: bytes | None = None,
               previous: quadsim.Result | None = None) -> ExportResult:
    """Write scene.png (if given), the plot PNGs, summary.json, samples.csv and gains.toml into `folder`."""
    out = ExportResult(Path(folder))
    out.folder.mkdir(parents=True, exist_ok=True)
    if scene_png is not None:
        p = out.folder / "scene.png"
        p.write_bytes(scene_png)
        out.files.append(p)
    try:
        out.files += _figures(result, out.folder, previous)
    except Exception as exc:  # plots are a bonus: never lose the data files over them
        out.warnings.append(f"plot PNGs failed: {exc}")
    summary = out.folder / "summary.json"
    summary.write_text(json.dumps(json_safe(result.summary()), indent=2, allow_nan=False) + "\n",
                       encoding="utf-8")
    out.files.append(summary)
    out.files.append(write_csv(result, out.folder / "samples.csv"))
    gains = out.folder / "gains.toml"
    gains.write_text(gains_text(result.scenario.gains, result.scenario.trajectory), encoding="utf-8")
    out.files.append(gains)
    return out


def _figures(result, folder: Path, previous) -> list[Path]:
    from quadsim.files.figures import save_report_figures  # matplotlib (Agg) is imported on first export only

    return save_report_figures(result, folder, ghost=previous)

