"""Report figures: real PNGs from a real flight, the plotted data equal the result's arrays, bad input
raises ValueError naming the field, and rendering is safe from worker threads."""

from __future__ import annotations

import dataclasses
import io
import os
import subprocess
import sys
import threading
from pathlib import Path

import matplotlib.image as mpimg
import numpy as np
import pytest

import quadsim
from quadsim.files.figures import (
    FIGURE_NAMES,
    figure_attitude,
    figure_errors,
    figure_path_3d,
    figure_rotors,
    figure_xyz,
    save_report_figures,
)

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def result() -> quadsim.Result:
    """PD on the diamond helix (9 s, 900 samples)."""
    return quadsim.simulate(quadsim.Scenario())


@pytest.fixture(scope="module")
def ghost() -> quadsim.Result:
    return quadsim.simulate(quadsim.Scenario(gains=quadsim.default_gains("lqr", "tuned")))


def _lines(ax) -> dict:
    return {line.get_label(): line for line in ax.get_lines()}


def _pixels(png: bytes | str) -> np.ndarray:
    return mpimg.imread(io.BytesIO(png) if isinstance(png, bytes) else png, format="png")


# ------------------------------------------------------------------------------------------------ files


def test_save_report_figures_writes_valid_pngs(result, ghost, tmp_path):
    out = tmp_path / "not" / "yet" / "there"
    paths = save_report_figures(result, out, prefix="pd_", dpi=100, ghost=ghost)
    assert [p.name for p in paths] == [f"pd_{n}.png" for n in FIGURE_NAMES]
    assert sorted(p.name for p in out.iterdir()) == sorted(p.name for p in paths)
    for p in paths:
        data = p.read_bytes()
        assert data[:8] == PNG_MAGIC, p.name
        assert len(data) > 10_000, (p.name, len(data))
        img = _pixels(str(p))
        assert img.ndim == 3 and img.shape[2] in (3, 4), p.name
        assert img.shape[0] > 300 and img.shape[1] > 500, (p.name, img.shape)
        rgb = img[..., :3].reshape(-1, 3)
        assert rgb.var(axis=0).sum() > 1e-3, f"{p.name} is (nearly) a single colour"
        # mostly white background, with coloured data lines drawn on it (not just black axes and text)
        assert (rgb.mean(axis=1) > 0.95).mean() > 0.5, p.name
        coloured = rgb.max(axis=1) - rgb.min(axis=1) > 0.3
        assert coloured.sum() > 1000, f"{p.name}: no data lines drawn ({coloured.sum()} coloured pixels)"


def test_dpi_scales_the_image(result, tmp_path):
    (small,) = [p for p in save_report_figures(result, tmp_path / "a", dpi=50) if p.stem == "xyz"]
    (large,) = [p for p in save_report_figures(result, tmp_path / "b", dpi=100) if p.stem == "xyz"]
    hs, ws = _pixels(str(small)).shape[:2]
    hl, wl = _pixels(str(large)).shape[:2]
    assert (hl, wl) == (2 * hs, 2 * ws)
    fig = figure_xyz(result)
    w_in, h_in = fig.get_size_inches()
    assert (wl, hl) == (round(100 * w_in), round(100 * h_in))


# -------------------------------------------------------------------------------------- plotted data


def test_xyz_lines_are_the_result_arrays(result):
    fig = figure_xyz(result)
    axes = fig.axes
    assert len(axes) == 3
    for i, ax in enumerate(axes):
        lines = _lines(ax)
        np.testing.assert_array_equal(lines["actual"].get_xdata(), result.t_s)
        np.testing.assert_array_equal(lines["actual"].get_ydata(), result.pos_m[:, i])
        np.testing.assert_array_equal(lines["desired"].get_xdata(), result.t_s)
        np.testing.assert_array_equal(lines["desired"].get_ydata(), result.ref.pos_m[:, i])
        assert lines["desired"].get_linestyle() == "--"
        assert lines["actual"].get_linestyle() == "-"
        assert ax.get_ylabel() == f"{'xyz'[i]} [m]"
    assert axes[-1].get_xlabel() == "t [s]"
    # the flight is not trivially on the reference: desired and actual really differ
    assert np.abs(result.pos_m[:, 1] - result.ref.pos_m[:, 1]).max() > 0.05


def test_errors_lines_are_the_error_and_its_norm(result):
    top, bottom = figure_errors(result).axes
    err = result.pos_m - result.ref.pos_m
    lines = _lines(top)
    for i, name in enumerate(("ex", "ey", "ez")):
        np.testing.assert_allclose(lines[name].get_ydata(), err[:, i], rtol=0, atol=1e-15)
    norm = next(line for line in bottom.get_lines() if line.get_label().startswith("‖"))
    np.testing.assert_allclose(norm.get_ydata(), np.linalg.norm(err, axis=1), rtol=0, atol=1e-15)
    # the RMSE line is at √MSE of the metrics, which is the mean of the plotted norm squared
    rmse = next(line for line in bottom.get_lines() if line.get_label().startswith("RMSE"))
    np.testing.assert_allclose(rmse.get_ydata()[0], result.metrics.rmse_m)
    np.testing.assert_allclose(np.mean(np.asarray(norm.get_ydata()) ** 2), result.metrics.mse_m2, rtol=1e-9)


def test_attitude_is_in_degrees(result):
    axes = figure_attitude(result).axes
    assert len(axes) == 3
    for i, ax in enumerate(axes):
        np.testing.assert_allclose(ax.get_lines()[0].get_ydata(), np.degrees(result.euler_rad[:, i]))
        assert ax.get_ylabel().endswith("[deg]")


def test_rotor_lines_and_limits(result):
    (ax,) = figure_rotors(result).axes
    lines = _lines(ax)
    for i in range(4):
        np.testing.assert_array_equal(lines[f"rotor {i + 1}"].get_ydata(), result.rotor_thrust_N[:, i])
    f_min, f_max = result.scenario.vehicle.rotor_thrust_limits_N
    horizontal = sorted({float(line.get_ydata()[0]) for line in ax.get_lines()
                         if np.ptp(np.asarray(line.get_ydata(), dtype=float)) == 0.0 and line.get_color() == "tab:red"})
    assert horizontal == pytest.approx([f_min, f_max])
    lo, hi = ax.get_ylim()
    assert lo < f_min and hi > f_max
    assert ax.get_ylabel() == "rotor thrust [N]"


def test_path_3d_draws_target_flown_markers_and_ghost(result, ghost):
    fig = figure_path_3d(result, ghost=ghost)
    (ax,) = fig.axes
    assert ax.name == "3d"
    lines = _lines(ax)
    x, y, z = lines["flown"].get_data_3d()
    np.testing.assert_array_equal(np.column_stack([x, y, z]), result.pos_m)
    assert lines["target"].get_linestyle() == "--"
    gx, gy, gz = next(line for label, line in lines.items() if label.startswith("ghost")).get_data_3d()
    np.testing.assert_array_equal(np.column_stack([gx, gy, gz]), ghost.pos_m)
    tx, ty, tz = lines["target"].get_data_3d()
    # the target is the whole diamond: its corners (y, z) = (±√2, √2), (0, 2√2) are on it
    assert max(tz) == pytest.approx(2 * np.sqrt(2), abs=1e-6)
    assert max(ty) == pytest.approx(np.sqrt(2), abs=1e-6) and min(ty) == pytest.approx(-np.sqrt(2), abs=1e-6)
    assert {c.get_label() for c in ax.collections} >= {"start", "goal"}
    assert (ax.get_xlabel(), ax.get_ylabel(), ax.get_zlabel()) == ("x [m]", "y [m]", "z [m]")
    title = fig.get_suptitle()
    assert "PD" in title and "diamond" in title and f"{result.metrics.mse_m2:.4f}" in title
    # every point drawn lies inside the axes limits
    for lim, arr in zip((ax.get_xlim(), ax.get_ylim(), ax.get_zlim()), (x, y, z), strict=True):
        assert lim[0] <= min(arr) and max(arr) <= lim[1]
    assert len(_lines(figure_path_3d(result).axes[0])) == 2  # no ghost: target and flown only


def test_non_finite_samples_are_gaps_not_errors(result):
    pos = result.pos_m.copy()
    pos[-5:] = np.inf
    broken = dataclasses.replace(result, pos_m=pos)
    for make in (figure_path_3d, figure_xyz, figure_errors):
        make(broken).savefig(io.BytesIO(), format="png", dpi=40)


# -------------------------------------------------------------------------------------------- errors


def test_bad_result_names_the_field(result):
    empty = dataclasses.replace(result, t_s=np.empty(0), pos_m=np.empty((0, 3)))
    short = dataclasses.replace(result, pos_m=result.pos_m[:-1])
    for make in (figure_path_3d, figure_xyz, figure_errors, figure_attitude, figure_rotors):
        with pytest.raises(ValueError, match=r"^result: expected a quadsim Result"):
            make(None)
        with pytest.raises(ValueError, match=r"^result\.t_s: the result has no samples"):
            make(empty)
        with pytest.raises(ValueError, match=r"^result\.pos_m: expected shape \(900, 3\)"):
            make(short)
    with pytest.raises(ValueError, match=r"^ghost: expected a quadsim Result"):
        figure_path_3d(result, ghost="last run")
    with pytest.raises(ValueError, match=r"^ghost\.t_s"):
        figure_path_3d(result, ghost=empty)


def test_bad_save_arguments_name_the_field(result, tmp_path):
    a_file = tmp_path / "file.txt"
    a_file.write_text("not a directory")
    with pytest.raises(ValueError, match=r"^out_dir: cannot create"):
        save_report_figures(result, a_file)
    with pytest.raises(ValueError, match=r"^out_dir: cannot create"):
        save_report_figures(result, a_file / "below")
    with pytest.raises(ValueError, match=r"^out_dir: expected a path"):
        save_report_figures(result, 42)
    with pytest.raises(ValueError, match=r"^prefix"):
        save_report_figures(result, tmp_path, prefix="../escape_")
    with pytest.raises(ValueError, match=r"^dpi"):
        save_report_figures(result, tmp_path, dpi=0)
    with pytest.raises(ValueError, match=r"^dpi"):
        save_report_figures(result, tmp_path, dpi="high")
    with pytest.raises(ValueError, match=r"^result\.t_s"):
        save_report_figures(dataclasses.replace(result, t_s=np.empty(0)), tmp_path)
    with pytest.raises(ValueError, match=r"^ghost"):
        save_report_figures(result, tmp_path, ghost=object())
    assert list(tmp_path.iterdir()) == [a_file]  # nothing written on bad input


# ----------------------------------------------------------------------------------- headless / threads


def test_threads_render_the_same_pixels_as_the_main_thread(result):
    def render() -> bytes:
        buf = io.BytesIO()
        figure_xyz(result).savefig(buf, format="png", dpi=60)
        return buf.getvalue()

    expected = _pixels(render())
    out: dict[int, np.ndarray] = {}
    errors: list[BaseException] = []

    def work(k: int) -> None:
        try:
            out[k] = _pixels(render())
        except BaseException as exc:  # noqa: BLE001 - reported below
            errors.append(exc)

    threads = [threading.Thread(target=work, args=(k,)) for k in range(4)]
    for th in threads:
        th.start()
    for th in threads:
        th.join(timeout=60)
    assert not errors, errors
    assert sorted(out) == [0, 1, 2, 3]
    for img in out.values():
        np.testing.assert_array_equal(img, expected)


def test_module_never_touches_pyplot():
    code = ("import sys, quadsim, quadsim.files.figures as f; r = quadsim.simulate(quadsim.Scenario()); "
            "import io; f.figure_xyz(r).savefig(io.BytesIO(), format='png'); "
            "f.figure_path_3d(r).savefig(io.BytesIO(), format='png'); "
            "assert 'matplotlib.pyplot' not in sys.modules, 'pyplot imported'")
    root = str(Path(quadsim.__file__).resolve().parent.parent)
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(filter(None, (root, os.environ.get("PYTHONPATH"))))}
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=240, env=env)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout == ""  # no prints
