"""Export of the shown run: a PNG of the 3D view (rendered by the browser), plot PNGs (matplotlib,
headless), the run's JSON summary, CSV samples and gains TOML, into `<exports>/<timestamp>/`; the session then
offers them as one zip download.

scene.png (`render_scene`) is the browser's render from a camera framed to the run (the reference,
start/goal, the flown path up to where it stopped, the ghost: `app.scene_geometry.bbox_camera` at the
render's own aspect), under a title band (controller, trajectory, MSE, status) with a legend of
what is drawn burned in (`compose_scene`).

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
from quadsim.model.controllers import label_of
from quadsim_app.scene_geometry import ERROR_COLOR_MAX_M, bbox_camera, hex_rgb, look_at_wxyz, run_points

TRAJECTORIES_SAVED_WITH_GAINS = ("minsnap",)  # trajectories written into gains files ([trajectory] table)
SCENE_SIZE_PX = (1920, 1080)  # scene.png (width, height), whatever the window size
TITLE_PX = 64  # the title band above the render
RENDER_FOV_RAD = 0.9  # the render camera's vertical field of view
RENDER_FILL = 0.9  # the framed content spans up to this share of the render
RENDER_MIN_HALF_M = 0.3  # framed at least ±0.3 m around its centre (the 4× vehicle is ~0.5 m across)
FONT_FILES = ("DejaVuSans.ttf", "/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf")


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


def scene_title(result: quadsim.Result) -> str:
    """The title burned into scene.png: controller, trajectory, MSE (and a diverged run's time)."""
    sc = result.scenario
    mse = result.metrics.mse_m2
    text = f"{label_of(sc.gains.name)} · {sc.trajectory.title} · MSE {mse:.4g} m²" if np.isfinite(mse) else (
        f"{label_of(sc.gains.name)} · {sc.trajectory.title} · MSE —")
    if result.status == "diverged":
        text += f" · DIVERGED at t = {result.metrics.flight_time_s:.2f} s"
    return text


def scene_legend(result: quadsim.Result, previous: quadsim.Result | None) -> list[tuple[str, object]]:
    """[(text, colour)] of what scene.png shows; a colour is '#rrggbb' or a (start, end) pair (a
    colour scale)."""
    items: list[tuple[str, object]] = [
        ("reference", "#285adc"),
        (f"flown path: error 0 → ≥ {100 * ERROR_COLOR_MAX_M:.0f} cm", ("#2ca02c", "#d62728")),
        ("start", "#1eaa3c"), ("goal", "#dc2828")]
    if previous is not None:
        items.insert(2, ("previous run", "#bebebe"))
    if result.status == "diverged":
        items.append(("where it diverged", "#c80000"))
    return items


def _font(size: int):
    from PIL import ImageFont

    for name in FONT_FILES:
        try:
            return ImageFont.truetype(name, size)
        except OSError:
            continue
    try:
        return ImageFont.load_default(size=size)
    except TypeError:  # Pillow without FreeType sizes
        return ImageFont.load_default()


def compose_scene(render: np.ndarray, title: str, legend: list[tuple[str, object]], *,
                  size: tuple[int, int] = SCENE_SIZE_PX) -> np.ndarray:
    """scene.png's pixels (H, W, 3) uint8: a white title band (TITLE_PX) with `title`, the render
    below it (RGBA over white; resized to fill the rest if it is another size) and a legend box
    in its upper left corner."""
    from PIL import Image, ImageDraw

    w, h = size
    img = Image.new("RGB", (w, h), "white")
    body = Image.open(io.BytesIO(png_bytes(render))).convert("RGB")
    if body.size != (w, h - TITLE_PX):
        body = body.resize((w, h - TITLE_PX), Image.Resampling.LANCZOS)
    img.paste(body, (0, TITLE_PX))
    draw = ImageDraw.Draw(img)
    draw.line([(0, TITLE_PX - 1), (w, TITLE_PX - 1)], fill=(200, 200, 200), width=2)
    draw.text((24, TITLE_PX // 2), title, fill=(20, 20, 20), font=_font(34), anchor="lm")
    font, row, pad, swatch = _font(24), 36, 14, 44
    width = pad * 3 + swatch + max(int(draw.textlength(text, font=font)) for text, _ in legend)
    x0, y0 = 20, TITLE_PX + 20
    draw.rectangle([x0, y0, x0 + width, y0 + 2 * pad + row * len(legend)], fill=(255, 255, 255),
                   outline=(160, 160, 160), width=2)
    for k, (text, color) in enumerate(legend):
        y = y0 + pad + row * k + row // 2
        if isinstance(color, tuple):  # a colour scale
            a, b = (np.array(hex_rgb(c), float) for c in color)
            for i in range(swatch):
                c = tuple(int(v) for v in np.round(a + (b - a) * i / (swatch - 1)))
                draw.line([(x0 + pad + i, y - 4), (x0 + pad + i, y + 4)], fill=c)
        else:
            draw.rectangle([x0 + pad, y - 4, x0 + pad + swatch, y + 4], fill=hex_rgb(color))
        draw.text((x0 + 2 * pad + swatch, y), text, fill=(30, 30, 30), font=font, anchor="lm")
    return np.asarray(img)


def render_pose(result: quadsim.Result, previous: quadsim.Result | None, width: int, height: int,
                fov_rad: float = RENDER_FOV_RAD) -> dict:
    """get_render's camera (wxyz, position, fov) framing the run at the render's aspect."""
    position, look_at = bbox_camera(run_points(result, previous), fov_rad, aspect=width / height, fill=RENDER_FILL,
                                    min_half_m=RENDER_MIN_HALF_M)
    return {"wxyz": look_at_wxyz(position, look_at), "position": position, "fov": fov_rad}


def render_scene(client, result: quadsim.Result, previous: quadsim.Result | None = None, *,
                 size: tuple[int, int] = SCENE_SIZE_PX, timeout: float | None = 10.0) -> bytes:
    """scene.png of the drawn run: the tab's browser renders the scene from a camera framed to the
    run (its own view stays as it is), then the title and legend are burned in."""
    w, h = size
    render = client.get_render(h - TITLE_PX, w, transport_format="png", timeout=timeout,
                               **render_pose(result, previous, w, h - TITLE_PX))
    return png_bytes(compose_scene(render, scene_title(result), scene_legend(result, previous), size=size))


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

