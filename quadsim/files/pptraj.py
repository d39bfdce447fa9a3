"""Trajectories as crazyswarm2's piecewise-polynomial CSV: the file `uploadTrajectory` reads
(crazyswarm2's crazyflie_py/uav_trajectory.py `Trajectory.loadcsv`; whoenig/uav_trajectories writes
it): a header line `duration,x^0,…,x^7,y^0,…,y^7,z^0,…,z^7,yaw^0,…,yaw^7`, then one row per piece,
its duration [s] and the coefficients of x, y, z [m] and yaw [rad] in the time since the piece's
start (`quadsim.model.pptraj`).
"""

from __future__ import annotations

import csv
import io
from pathlib import Path

from quadsim.model._validate import FieldError
from quadsim.model.pptraj import N_COEFF, ROW, PiecewisePolynomial, pieces_of
from quadsim.model.trajectories import Trajectory

HEADER = ["duration", *(f"{axis}^{k}" for axis in ("x", "y", "z", "yaw") for k in range(N_COEFF))]
"""The CSV's columns."""


def pptraj_csv(trajectory: Trajectory, *, piece_s: float = 0.1) -> str:
    """The trajectory as crazyswarm2's CSV text (`pieces_of`: minimum snap exactly, anything else
    interpolated on pieces of about piece_s). Every number is written with repr: read back, it is
    the same float.

    Examples
    --------
    >>> from quadsim.model.trajectories import MinimumSnap
    >>> text = pptraj_csv(MinimumSnap())
    >>> text.splitlines()[0][:24], len(text.splitlines())
    ('duration,x^0,x^1,x^2,x^3', 4)
    """
    out = io.StringIO()
    out.write(",".join(HEADER) + "\n")
    for row in pieces_of(trajectory, piece_s=piece_s):
        out.write(",".join(repr(float(x)) for x in row) + "\n")
    return out.getvalue()


def trajectory_from_pptraj_csv(text: str) -> PiecewisePolynomial:
    """A trajectory of crazyswarm2's CSV text (a header line, then rows of 33 numbers; a row may
    end with a comma, as some writers leave one).

    Raises
    ------
    ValueError
        A FieldError naming the row (`pptraj[i]`) that is not 33 numbers, or `pptraj` for a file
        without rows.
    """
    rows: list[tuple[float, ...]] = []
    for i, rec in enumerate(csv.reader(io.StringIO(text))):
        cells = [c.strip() for c in rec]
        while cells and cells[-1] == "":
            cells.pop()
        if not cells or cells[0].startswith("#"):
            continue
        if i == 0 and cells[0].lower().startswith("duration"):
            continue
        try:
            vals = tuple(float(c) for c in cells)
        except ValueError:
            raise FieldError(f"pptraj[{len(rows)}]", f"expected numbers, got {','.join(cells)[:60]!r}") from None
        if len(vals) != ROW:
            raise FieldError(f"pptraj[{len(rows)}]", f"expected {ROW} numbers (duration and 4 × 8 coefficients), "
                             f"got {len(vals)}")
        rows.append(vals)
    if not rows:
        raise FieldError("pptraj", "no pieces: expected a header line and rows of 33 numbers")
    return PiecewisePolynomial(pieces=tuple(rows))


def load_pptraj(path: str | Path) -> PiecewisePolynomial:
    """The trajectory of a crazyswarm2 CSV file (`trajectory_from_pptraj_csv`).

    Raises
    ------
    ValueError
        Naming pptraj if the file cannot be read, or the row that is wrong.
    """
    try:
        text = Path(path).read_text(encoding="utf-8")
    except OSError as exc:
        raise FieldError("pptraj", f"cannot read {path}: {exc.strerror or exc}") from None
    return trajectory_from_pptraj_csv(text)
