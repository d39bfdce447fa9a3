"""Report-style figures of a flight (the report's Figures 3-5 and friends), headless.

Every function builds its own `matplotlib.figure.Figure` on an Agg canvas: no pyplot, no global
rcParams changes, no display, so they may be called from a server worker thread (each call owns its
figure; matplotlib caches fonts per thread). Inputs are checked and a bad one raises ValueError
naming the field.

    import quadsim
    from quadsim.files.figures import save_report_figures
    paths = save_report_figures(quadsim.simulate(), "out/", prefix="pd_diamond_")

(`save_report_figures` has an example that runs.)
"""

from __future__ import annotations

import math
import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any, Protocol, cast

import numpy as np
import numpy.typing as npt
from matplotlib.artist import Artist
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.ticker import MaxNLocator
from mpl_toolkits.mplot3d import Axes3D  # noqa: F401  (registers the "3d" projection)

from quadsim.model.controllers import label_of
from quadsim.simulation.simulate import Result

__all__ = [
    "FIGURE_NAMES", "figure_attitude", "figure_comparison", "figure_errors", "figure_path_3d", "figure_rotors",
    "figure_xyz",
    "save_report_figures",
]

FIGURE_NAMES = ("path3d", "xyz", "errors", "attitude", "rotors")
"""File stems written by save_report_figures, in order."""

AXIS_NAMES = ("x", "y", "z")
ROTOR_COLOURS = ("C0", "C1", "C2", "C3")
TARGET_STYLE: dict[str, Any] = dict(color="0.25", linestyle="--", linewidth=1.4)
FLOWN_COLOUR = "C0"


# ---------------------------------------------------------------------------------------------- checks


def _check_result(result: object, name: str = "result") -> int:
    """Number of samples N of a plottable Result; ValueError naming the field otherwise."""
    if not isinstance(result, Result):
        raise ValueError(f"{name}: expected a quadsim Result, got {type(result).__name__}")
    t = np.asarray(result.t_s)
    if t.ndim != 1 or t.size == 0:
        raise ValueError(f"{name}.t_s: the result has no samples to plot (shape {t.shape})")
    n = t.size
    for field, arr, cols in (
        ("pos_m", result.pos_m, 3), ("ref.pos_m", result.ref.pos_m, 3), ("euler_rad", result.euler_rad, 3),
        ("rotor_thrust_N", result.rotor_thrust_N, 4),
    ):
        shape = np.shape(arr)
        if shape != (n, cols):
            raise ValueError(f"{name}.{field}: expected shape ({n}, {cols}) to match t_s, got {shape}")
    return n


def _finite(a: npt.ArrayLike) -> np.ndarray:
    """float copy with ±inf replaced by NaN (matplotlib leaves a gap at NaN; inf breaks autoscaling)."""
    a = np.array(a, dtype=float)
    a[~np.isfinite(a)] = np.nan
    return a


def _new_figure(width_in: float, height_in: float) -> Figure:
    # Fixed margins in inches instead of a layout engine: constrained layout would double the
    # rendering time (an extra layout pass at save time), and the tick labels here are short.
    fig = Figure(figsize=(width_in, height_in))
    FigureCanvasAgg(fig)
    return fig


def _margins(fig: Figure, *, top_in: float, bottom_in: float, left_in: float = 0.85, right_in: float = 0.25,
             hspace: float = 0.12) -> None:
    w, h = fig.get_size_inches()
    fig.subplots_adjust(left=left_in / w, right=1.0 - right_in / w, bottom=bottom_in / h, top=1.0 - top_in / h,
                        hspace=hspace)


def _suptitle(fig: Figure, text: str) -> None:
    fig.suptitle(text, fontsize=11, y=1.0 - 0.1 / fig.get_size_inches()[1], va="top")


def _bottom_legend(fig: Figure, ncols: int, handles: Sequence[Artist] | None = None) -> None:
    """One row of legend entries centred along the bottom edge of the figure (never over the data)."""
    kw = {} if handles is None else {"handles": handles}
    fig.legend(loc="lower center", bbox_to_anchor=(0.5, 0.0), ncols=ncols, fontsize=9, frameon=False, **kw)


def _label(result: Result) -> str:
    sc = result.scenario
    return f"{label_of(sc.gains.name)} · {sc.trajectory.name or type(sc.trajectory).__name__}"


def _title(result: Result) -> str:
    m = result.metrics
    mse = f"{m.mse_m2:.4f} m²" if math.isfinite(m.mse_m2) else "n/a"
    return f"{_label(result)} — MSE {mse}, {m.status.replace('_', ' ')} at {m.flight_time_s:.2f} s"


def _time_axes(fig: Figure, rows: int) -> list[Axes]:
    axes = fig.subplots(rows, 1, sharex=True, squeeze=False)[:, 0]
    for ax in axes:
        ax.grid(True, alpha=0.3)
    axes[-1].set_xlabel("t [s]")
    return list(axes)


# --------------------------------------------------------------------------------------------- figures


def figure_path_3d(result: Result, *, ghost: Result | None = None) -> Figure:
    """3D flown path (solid) over the target trajectory (dashed), start and goal markers, axes in m
    (report Figure 3). `ghost`: another Result (e.g. the previous run) drawn faint behind it."""
    _check_result(result)
    if ghost is not None:
        _check_result(ghost, "ghost")
    sc = result.scenario
    t_end = max(float(result.t_s[-1]), float(getattr(sc.trajectory, "duration_s", 0.0)))
    target = _finite(sc.trajectory.evaluate(np.linspace(0.0, t_end, 801)).pos_m)
    flown = _finite(result.pos_m)
    start = np.asarray(sc.start, dtype=float)
    goal = np.asarray(sc.stop, dtype=float)

    # Equal-ish aspect: each axis' box side proportional to its data range, but at least 30 % of the
    # largest, so a flat path (the circle's 0.5 m climb) keeps a readable height.
    clouds = [target, flown, start[None], goal[None]]
    ghost_pos = None if ghost is None else _finite(ghost.pos_m)
    if ghost_pos is not None:
        clouds.append(ghost_pos)
    pts = np.vstack(clouds)
    with np.errstate(all="ignore"):
        lo, hi = np.nanmin(pts, axis=0), np.nanmax(pts, axis=0)
    lo, hi = np.where(np.isfinite(lo), lo, -1.0), np.where(np.isfinite(hi), hi, 1.0)
    span = hi - lo
    side = np.maximum(span, 0.3 * max(span.max(), 0.1))
    aspect = side / side.max()
    mid = (lo + hi) / 2.0
    half = 0.52 * side

    fig = _new_figure(7.4, 4.4 + 2.2 * aspect[2])
    h = fig.get_size_inches()[1]
    ax = cast("Axes3D", fig.add_axes((0.02, 0.45 / h, 0.94, 1.0 - 0.85 / h), projection="3d"))
    ax.plot(*target.T, label="target", **TARGET_STYLE)
    if ghost is not None and ghost_pos is not None:
        ax.plot(*ghost_pos.T, color="tab:orange", alpha=0.45, linewidth=1.3,
                label=f"ghost ({_label(ghost)}, MSE {ghost.metrics.mse_m2:.4f} m²)")
    ax.plot(*flown.T, color=FLOWN_COLOUR, linewidth=1.8, label="flown")
    ax.scatter(*start, color="tab:green", s=50, marker="o", depthshade=False, label="start", zorder=5)
    ax.scatter(*goal, color="tab:red", s=80, marker="X", depthshade=False, label="goal", zorder=5)

    for i, (axis, set_lim) in enumerate(((ax.xaxis, ax.set_xlim), (ax.yaxis, ax.set_ylim), (ax.zaxis, ax.set_zlim))):
        set_lim(mid[i] - half[i], mid[i] + half[i])
        # fewer ticks on a short box side, so the labels do not run into each other
        axis.set_major_locator(MaxNLocator(nbins=max(2, round(6 * aspect[i]) + 1), steps=[1, 2, 2.5, 5, 10]))
    ax.set_box_aspect(tuple(aspect), zoom=0.92 + 0.25 * (1.0 - aspect[2]))
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_zlabel("z [m]", labelpad=9)
    ax.view_init(elev=22, azim=-58)
    _suptitle(fig, _title(result))
    _bottom_legend(fig, 5)
    return fig


def figure_xyz(result: Result) -> Figure:
    """x, y, z desired (dashed) and actual (solid) vs time, three stacked subplots (report Figures 4/5)."""
    _check_result(result)
    t = result.t_s
    fig = _new_figure(8.0, 7.0)
    axes = _time_axes(fig, 3)
    _margins(fig, top_in=0.45, bottom_in=0.85)
    for i, ax in enumerate(axes):
        ax.plot(t, _finite(result.ref.pos_m[:, i]), label="desired", **TARGET_STYLE)
        ax.plot(t, _finite(result.pos_m[:, i]), color=FLOWN_COLOUR, linewidth=1.6, label="actual")
        ax.set_ylabel(f"{AXIS_NAMES[i]} [m]")
    _bottom_legend(fig, 2, handles=axes[0].get_lines())
    _suptitle(fig, _title(result))
    return fig


def figure_errors(result: Result) -> Figure:
    """Position error p - p_des per axis (top) and its norm with the RMSE (bottom) vs time [s, m]."""
    _check_result(result)
    t = result.t_s
    err = _finite(result.pos_m - result.ref.pos_m)
    fig = _new_figure(8.0, 5.8)
    top, bottom = _time_axes(fig, 2)
    _margins(fig, top_in=0.45, bottom_in=0.85)
    for i in range(3):
        top.plot(t, err[:, i], color=f"C{i}", linewidth=1.4, label=f"e{AXIS_NAMES[i]}")
    top.axhline(0.0, color="0.4", linewidth=0.8)
    top.set_ylabel("error [m]")
    bottom.plot(t, np.linalg.norm(err, axis=1), color="k", linewidth=1.6, label="‖p − p_des‖")
    rmse = result.metrics.rmse_m
    if math.isfinite(rmse):
        bottom.axhline(rmse, color="tab:red", linestyle=":", linewidth=1.3, label=f"RMSE {rmse:.3f} m")
    bottom.set_ylabel("‖error‖ [m]")
    bottom.set_ylim(bottom=0.0)
    _bottom_legend(fig, 5, handles=[*top.get_lines()[:3], *bottom.get_lines()])
    _suptitle(fig, _title(result))
    return fig


def figure_attitude(result: Result) -> Figure:
    """Roll φ, pitch θ, yaw ψ (Z-X-Y Euler) [deg] vs time, three stacked subplots; yaw with its target."""
    _check_result(result)
    t = result.t_s
    deg = np.degrees(_finite(result.euler_rad))
    fig = _new_figure(8.0, 6.6)
    axes = _time_axes(fig, 3)
    _margins(fig, top_in=0.45, bottom_in=0.85)
    for i, (ax, name) in enumerate(zip(axes, ("roll φ", "pitch θ", "yaw ψ"), strict=True)):
        ax.plot(t, deg[:, i], color=f"C{i}", linewidth=1.5, label=name)
        ax.set_ylabel(f"{name} [deg]")
    yaw_ref = np.shape(result.ref.yaw_rad) == t.shape
    if yaw_ref:
        axes[2].plot(t, np.degrees(_finite(result.ref.yaw_rad)), label="yaw desired", **TARGET_STYLE)
    _bottom_legend(fig, 4, handles=[line for ax in axes for line in ax.get_lines()])
    _suptitle(fig, _title(result))
    return fig


def figure_rotors(result: Result) -> Figure:
    """The four rotor thrusts [N] vs time with the per-rotor thrust limits and the hover thrust."""
    _check_result(result)
    t = result.t_s
    thrust = _finite(result.rotor_thrust_N)
    veh = result.scenario.vehicle
    f_min, f_max = veh.rotor_thrust_limits_N
    fig = _new_figure(8.0, 4.6)
    (ax,) = _time_axes(fig, 1)
    _margins(fig, top_in=0.65, bottom_in=0.85)
    for i in range(4):  # widest first, so rotors that agree still show as nested lines
        ax.plot(t, thrust[:, i], color=ROTOR_COLOURS[i], linewidth=2.6 - 0.5 * i, label=f"rotor {i + 1}")
    ax.axhline(f_max, color="tab:red", linestyle="--", linewidth=1.2, label=f"limits {f_min:.4f} / {f_max:.4f} N")
    ax.axhline(f_min, color="tab:red", linestyle="--", linewidth=1.2)
    ax.axhline(veh.hover_thrust_N / 4.0, color="0.4", linestyle=":", linewidth=1.1, label="hover m·g/4")
    ax.set_ylabel("rotor thrust [N]")
    with np.errstate(all="ignore"):
        lo, hi = min(f_min, np.nanmin(thrust)), max(f_max, np.nanmax(thrust))
    if math.isfinite(lo) and math.isfinite(hi):
        ax.set_ylim(lo - 0.05 * (hi - lo), hi + 0.05 * (hi - lo))
    _bottom_legend(fig, 6)
    sat = result.metrics.rotor_limit_fraction
    _suptitle(fig, f"{_title(result)}\na rotor at a thrust limit in {100 * sat:.1f} % of samples")
    return fig


# ------------------------------------------------------------------------------------------------ save


def save_report_figures(result: Result, out_dir: str | os.PathLike[str], *, prefix: str = "", dpi: float = 120,
                        ghost: Result | None = None) -> list[Path]:
    """Write the report's figures of a flight as PNG files.

    <prefix>path3d.png, xyz.png, errors.png, attitude.png, rotors.png (FIGURE_NAMES) go into
    out_dir, created if missing.

    Parameters
    ----------
    result : Result
        The flight to draw.
    out_dir : str or path-like
        The folder to write into.
    prefix : str, default ""
        Prepended to each file name (no path separators).
    dpi : float, default 120
        The resolution, 10 … 1200 dots per inch.
    ghost : Result, optional
        Another flight (e.g. the previous run), drawn faint behind it in the 3D path figure.

    Returns
    -------
    list of pathlib.Path
        The files written, in the order above.

    Raises
    ------
    ValueError
        Naming the field, for a result or ghost without samples to plot or of mismatched
        shapes, a prefix with a path separator, a dpi out of range, or a folder that cannot be
        created or written.

    Examples
    --------
    >>> import tempfile
    >>> from quadsim import Hover, Scenario, simulate
    >>> from quadsim.files.figures import save_report_figures
    >>> r = simulate(Scenario(trajectory=Hover(duration_s=0.5), start_m=(0.1, 0.0, 1.0)))
    >>> with tempfile.TemporaryDirectory() as out:
    ...     paths = save_report_figures(r, out, prefix="hover_", dpi=50)
    ...     [p.name for p in paths], all(p.stat().st_size > 0 for p in paths)
    (['hover_path3d.png', 'hover_xyz.png', 'hover_errors.png', 'hover_attitude.png', 'hover_rotors.png'], True)
    """
    _check_result(result)
    if ghost is not None:
        _check_result(ghost, "ghost")
    if not isinstance(prefix, str) or any(sep in prefix for sep in ("/", "\\", "\0")):
        raise ValueError(f"prefix: expected a file-name prefix without path separators, got {prefix!r}")
    try:
        dpi = float(dpi)
    except (TypeError, ValueError):
        raise ValueError(f"dpi: expected a number, got {dpi!r}") from None
    if not (math.isfinite(dpi) and 10.0 <= dpi <= 1200.0):
        raise ValueError(f"dpi: must be between 10 and 1200, got {dpi}")
    try:
        out = Path(out_dir)
    except TypeError:
        raise ValueError(f"out_dir: expected a path, got {type(out_dir).__name__}") from None
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ValueError(f"out_dir: cannot create {str(out)!r}: {exc.strerror or exc}") from None
    if not os.access(out, os.W_OK | os.X_OK):
        raise ValueError(f"out_dir: {str(out)!r} is not writable")

    makers = {
        "path3d": lambda: figure_path_3d(result, ghost=ghost), "xyz": lambda: figure_xyz(result),
        "errors": lambda: figure_errors(result), "attitude": lambda: figure_attitude(result),
        "rotors": lambda: figure_rotors(result),
    }
    paths = []
    for stem in FIGURE_NAMES:
        path = out / f"{prefix}{stem}.png"
        fig = makers[stem]()
        try:
            fig.savefig(path, dpi=dpi, format="png")
        except OSError as exc:
            raise ValueError(f"out_dir: cannot write {str(path)!r}: {exc.strerror or exc}") from None
        paths.append(path)
    return paths


class Compared(Protocol):
    """What figure_comparison reads of a quadsim.studies.compare.Comparison (a layer above this one)."""

    @property
    def results(self) -> Mapping[str, Result]: ...


def figure_comparison(comparison: Compared) -> Figure:
    """Several controllers on one scenario: the 3D paths over the target (left), the error norm
    vs time overlaid (top right) and the MSE per controller (bottom right, log scale)."""
    results = list(comparison.results.items())
    if not results:
        raise ValueError("comparison: no results to plot")
    for name, r in results:
        _check_result(r, f"comparison.results[{name!r}]")
    fig = _new_figure(12.0, 6.0)
    first = results[0][1]
    sc = first.scenario
    t_end = max(max(float(r.t_s[-1]) for _, r in results), float(getattr(sc.trajectory, "duration_s", 0.0)))
    target = _finite(sc.trajectory.evaluate(np.linspace(0.0, t_end, 801)).pos_m)
    ax3 = cast("Axes3D", fig.add_axes((0.02, 0.12, 0.46, 0.78), projection="3d"))
    ax3.plot(target[:, 0], target[:, 1], target[:, 2], label="target", **TARGET_STYLE)
    ax_e = fig.add_axes((0.58, 0.56, 0.40, 0.34))
    ax_m = fig.add_axes((0.58, 0.12, 0.40, 0.30))
    names, mses = [], []
    for i, (name, r) in enumerate(results):
        c = f"C{i}"
        p = _finite(r.pos_m)
        ax3.plot(p[:, 0], p[:, 1], p[:, 2], color=c, linewidth=1.4, label=label_of(name))
        ax_e.plot(r.t_s, np.linalg.norm(_finite(r.pos_m - r.ref.pos_m), axis=1), color=c, linewidth=1.4,
                  label=label_of(name))
        names.append(label_of(name))
        mses.append(r.metrics.mse_m2 if math.isfinite(r.metrics.mse_m2) and r.metrics.mse_m2 > 0 else np.nan)
    ax3.set_xlabel("x [m]")
    ax3.set_ylabel("y [m]")
    ax3.set_zlabel("z [m]")
    ax_e.set_ylabel("‖p − p_des‖ [m]")
    ax_e.set_xlabel("t [s]")
    ax_e.set_ylim(bottom=0.0)
    ax_e.grid(True, alpha=0.3)
    ax_m.bar(names, mses, color=[f"C{i}" for i in range(len(names))])
    ax_m.set_yscale("log")
    ax_m.set_ylabel("MSE [m²]")
    ax_m.grid(True, axis="y", alpha=0.3)
    for i, (_name, r) in enumerate(results):
        if r.metrics.status == "diverged":
            ax_m.annotate("diverged", (i, ax_m.get_ylim()[0]), ha="center", va="bottom", fontsize=8, color="tab:red")
    _bottom_legend(fig, len(results) + 1, handles=ax3.get_lines())
    _suptitle(fig, f"{sc.trajectory.title or sc.trajectory.name}: " + ", ".join(
        f"{n} {m:.2e} m²" if math.isfinite(m) else f"{n} n/a" for n, m in zip(names, mses, strict=True)))
    return fig
