"""The texts of a tab's Result box besides the readout (app/plots.py): the 3D view's legend, the
error line, the "no run" line, the line counting a kernel compile, and the step metrics it shows."""

from __future__ import annotations

import html
import logging

import quadsim
from quadsim.model.controllers import label_of
from quadsim.simulation.metrics import step_response
from quadsim_app.plots import course_name

log = logging.getLogger(__name__)

LEGEND_MD = ("<small><b>3D view:</b> <span style='color:#285adc'>■</span> target · path colour = tracking "
             "error, <span style='color:#2ca02c'>green</span> 0 → <span style='color:#d62728'>red</span> "
             "≥ 20 cm · <span style='color:#999'>■</span> grey: previous run (same trajectory) · "
             "<span style='color:#285adc'>●</span> the reference now · <span style='color:#c80000'>●</span> "
             "where a run diverged · <span style='color:#141e78'>●</span> minimum-snap knots (drag the numbered "
             "handles to move the waypoints). Plots: drag to zoom (all follow), double-click to reset.</small>")


def error_markdown(text: str, note: str = "") -> str:
    """The error line: text (several lines become a list) and an optional note."""
    note = f"<br/><small>{html.escape(note)}</small>" if note else ""
    body = "<br/>".join(html.escape(line) for line in str(text).splitlines())
    return f'<span style="color:#c62828"><b>Error:</b> {body}</span>{note}'


def no_run_markdown(last: quadsim.Result | None) -> str:
    """The readout when the controls describe no valid run (the last run stays as the grey ghost)."""
    grey = ""
    if last is not None:
        sc = last.scenario
        grey = (f" Grey in the 3D view: the last run ({label_of(sc.gains.name)}, "
                f"{html.escape(course_name(last))}), for comparison.")
    return f"**No run**: the controls describe no valid flight (see the error below).{grey}"


def compiling_markdown(what: str, elapsed_s: float) -> str:
    """The result line while a run waits on its kernel variant being compiled (or loaded)."""
    return (f"⏳ **Compiling the simulator** (or loading it from the disk cache) for the {html.escape(what)}: "
            f"{elapsed_s:.0f} s. The first run of a "
            "controller / world / motor model on this machine compiles its kernel (about 15-25 s here); later "
            "starts load it from the disk cache in about a second.")


def step_metrics(result: quadsim.Result) -> dict | None:
    """The step response's metrics of a step run (None otherwise, or when they fail: the readout
    must not fail over a metric)."""
    try:
        return step_response(result)
    except Exception:  # the readout must not fail over a metric
        log.exception("step metrics failed")
        return None
