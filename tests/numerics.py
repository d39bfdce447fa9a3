"""Tolerances from what is computed, not from one machine's round-off.

A Riccati solve (or any solver) returns its answer with an error set by the problem's conditioning
and the solver's backward error, which change with the LAPACK build, the CPU and the library
versions. `roundoff_spread` measures it where the test runs: the same computation on inputs moved
by a few hundred ulps, whose answers differ by what the solver cannot resolve (plus a negligible
first-order change). A comparison of two mathematically equal results then allows a fixed multiple
of that spread."""

from __future__ import annotations

import dataclasses
import math

import numpy as np

EPS = np.finfo(float).eps
REL_NUDGE = 1e-13  # relative size of the input nudges (~450 ulp): far below any physical meaning
SAFETY = 10.0      # allowed error = SAFETY x the measured spread


def roundoff_spread(compute, nudge, *, probes: int = 4, seed: int = 0) -> float:
    """max over `probes` seeded nudges of max|compute(nudged) - compute(base)| / max|compute(base)|.
    nudge(rng) returns the nudged input; compute(None) is the base result."""
    rng = np.random.default_rng(seed)
    base = np.asarray(compute(None), dtype=float)
    scale = max(float(np.abs(base).max()), np.finfo(float).tiny)
    spread = 0.0
    for _ in range(probes):
        got = np.asarray(compute(nudge(rng)), dtype=float)
        spread = max(spread, float(np.abs(got - base).max()) / scale)
    return spread


def lqr_gain_tolerance(gains, vehicle, yaw_rad: float = 0.0) -> float:
    """Absolute tolerance on K (max-norm) for two designs of the same LQR problem: SAFETY x the
    round-off spread of `gains.design` under nudges of the Q and R weights, at least 100 eps."""

    def compute(g):
        return (gains if g is None else g).design(vehicle, yaw_rad).K

    def nudge(rng):
        def f(w):
            w = np.asarray(w, dtype=float)
            return tuple(w * (1.0 + REL_NUDGE * rng.uniform(-1.0, 1.0, w.shape)))

        return dataclasses.replace(gains, q_diag=f(gains.q_diag), r_diag=f(gains.r_diag))

    scale = float(np.abs(compute(None)).max())
    return SAFETY * max(roundoff_spread(compute, nudge), 10.0 * EPS) * scale


# ---- pinned numbers on any machine ----------------------------------------------------------------
#
# A pin records a computation's output with the fingerprint of the numerics it was made with
# (quadsim.runtime.numerics_fingerprint: CPU, the kernel's compile target, the BLAS libraries and
# their kernel family, the library versions). Where today's fingerprint equals the recorded one, the
# output must be the same to the bit ("bit-exact"). Elsewhere ("tolerance") every number is
# compared with a tolerance measured here: the same computation is repeated on inputs nudged by
# REL_NUDGE (every float of the scenario's vehicle, gains, trajectory and world), and a number may
# differ from its pin by SAFETY x the spread those nudges produce, plus a floor of `floor_rel`
# relative (the flight's length in steps x eps, for sums accumulated over a run). The nudged spread
# carries the computation's own conditioning (a Riccati solve with a stiff weighting, a double pole,
# a nearly flat crossover) into the tolerance, which a fixed 1e-9 cannot. Discrete outputs (counts,
# statuses, texts, the length of a list) must be equal unless a nudge changes them too. Sets (poles,
# crossovers) are compared order-free, matched to the pin by least total distance.

REPORT: list[tuple[str, str, str]] = []  # (what, mode, detail): printed at the end of the session (conftest)


def fingerprint() -> dict:
    """Today's numerics fingerprint (computed once per process)."""
    global _FINGERPRINT
    if _FINGERPRINT is None:
        from quadsim.runtime import numerics_fingerprint

        _FINGERPRINT = numerics_fingerprint()
    return _FINGERPRINT


_FINGERPRINT: dict | None = None


def pin_mode(recorded_env: dict) -> tuple[str, list[str]]:
    """("bit-exact", []) where today's fingerprint equals recorded_env, else ("tolerance", the keys
    that differ)."""
    today = fingerprint()
    differ = sorted(k for k in set(today) | set(recorded_env) if today.get(k) != recorded_env.get(k))
    return ("bit-exact", []) if not differ else ("tolerance", differ)


def report(what: str, mode: str, detail: str) -> None:
    """Record which mode a pinned comparison ran in, for the session's summary."""
    REPORT.append((what, mode, detail))


def _nudge_value(v, rng, rel):
    if isinstance(v, bool) or v is None:
        return v
    if isinstance(v, float):
        return v * (1.0 + rel * rng.uniform(-1.0, 1.0))
    if isinstance(v, tuple) and v and all(isinstance(x, float) and not isinstance(x, bool) for x in v):
        return tuple(x * (1.0 + rel * rng.uniform(-1.0, 1.0)) for x in v)
    if dataclasses.is_dataclass(v) and not isinstance(v, type):
        return nudge_record(v, rng, rel)
    return v


def nudge_record(rec, rng, rel: float = REL_NUDGE):
    """A copy of the frozen dataclass rec with each float field (and tuple of floats) moved by a
    relative rel·U(-1, 1), nested records likewise. A field whose nudged value the record refuses
    (a rule tying it to another field) keeps its value."""
    out = rec
    for f in dataclasses.fields(rec):
        if not f.init or f.name.startswith("_"):
            continue
        old = getattr(out, f.name)
        new = _nudge_value(old, rng, rel)
        if new is old:
            continue
        try:
            out = dataclasses.replace(out, **{f.name: new})
        except (ValueError, TypeError):
            pass
    return out


def nudge_scenario(sc, rng, rel: float = REL_NUDGE):
    """The scenario with its vehicle(s), gains, trajectory and world nudged (`nudge_record`); its
    settings (rates, tolerances: what decides the step counts) and its seed kept."""
    fields = {name: getattr(sc, name) for name in ("vehicle", "controller_vehicle", "gains", "trajectory",
                                                   "disturbance")}
    out = sc
    for name, v in fields.items():
        if v is None:
            continue
        try:
            out = out.with_(**{name: nudge_record(v, rng, rel)})
        except (ValueError, TypeError):
            pass
    return out


def _is_number(x) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool)


def _as_float(x):
    """A pinned number: floats may be stored as exact hex strings ('0x1.8p+1')."""
    if isinstance(x, str) and x.lstrip("-").startswith("0x"):
        return float.fromhex(x)
    return x


def _numeric_list(x) -> bool:
    """A (nested) list of numbers only: an array, compared normwise."""
    if not isinstance(x, list) or not x:
        return False
    return all(_is_number(_as_float(v)) or _numeric_list(v) for v in x)


def _flat(x) -> list[float]:
    if isinstance(x, list):
        return [v for e in x for v in _flat(e)]
    return [float(_as_float(x))]


def _match(got: list, want: list) -> list:
    """got reordered so that got[i] is the element matched to want[i] (least total distance;
    elements are numbers or lists of numbers of one shape)."""
    from scipy.optimize import linear_sum_assignment

    if len(got) != len(want) or len(got) < 2:
        return got
    g = np.array([_flat(e) for e in got])
    w = np.array([_flat(e) for e in want])
    if g.shape != w.shape or not (np.all(np.isfinite(g)) and np.all(np.isfinite(w))):
        return got
    cost = np.abs(g[None, :, :] - w[:, None, :]).sum(axis=2)
    rows, cols = linear_sum_assignment(cost)
    return [got[c] for c in cols[np.argsort(rows)]]


def _is_set(path: str, sets: tuple[str, ...]) -> bool:
    leaf = path.rsplit("/", 1)[-1]
    return leaf in sets


@dataclasses.dataclass
class Comparison:
    """The outcome of `compare`: the mismatches (path: got != want, with the tolerance), the number
    of values compared and the largest |got - want| / tolerance among them (and where)."""

    mismatches: list[str] = dataclasses.field(default_factory=list)
    compared: int = 0
    worst: float = 0.0
    worst_at: str = ""

    def ratio(self, got: float, want: float, tol: float, path: str) -> None:
        self.compared += 1
        r = abs(got - want) / tol if tol > 0 else (0.0 if got == want else math.inf)
        if r > self.worst:
            self.worst, self.worst_at = r, path
        if not r <= 1.0:
            self.mismatches.append(f"{path}: {got!r} != {want!r} (tolerance {tol:.3g})")


def _spread(base, probes: list, path: str, sets: tuple[str, ...]):
    """The tree of how far each probe's output moves from base: a float for a number, ('array', s)
    for a numeric list (its largest move, s), ('fixed', bool) for anything else (True: no probe
    changed it), or a dict / list of those mirroring base."""
    if isinstance(base, dict):
        return {k: _spread(v, [p.get(k) if isinstance(p, dict) else None for p in probes], f"{path}/{k}", sets)
                for k, v in base.items()}
    if _numeric_list(base):
        b = base
        s = 0.0
        for p in probes:
            if _is_set(path, sets):
                p = _match(p, b) if isinstance(p, list) else p
            if not _numeric_list(p) or np.shape(_flat(p)) != np.shape(_flat(b)) or len(p) != len(b):
                return ("fixed", False)
            s = max(s, float(np.max(np.abs(np.subtract(_flat(p), _flat(b))))))
        return ("array", s)
    if isinstance(base, list):
        if any(not isinstance(p, list) or len(p) != len(base) for p in probes):
            return ("fixed", False)
        return [_spread(v, [p[i] for p in probes], f"{path}[{i}]", sets) for i, v in enumerate(base)]
    b = _as_float(base)
    if _is_number(b) and isinstance(b, float) and math.isfinite(b):
        s = 0.0
        for p in probes:
            p = _as_float(p)
            if not (_is_number(p) and math.isfinite(float(p))):
                return ("fixed", False)
            s = max(s, abs(float(p) - b))
        return s
    return ("fixed", all(p == base for p in probes))


def spread_of(compute, nudge, *, probes: int = 3, seed: int = 0, sets: tuple[str, ...] = ()):
    """(base, spread tree): compute(None) and how far compute(nudge(rng)) moves each of its
    numbers over `probes` seeded nudges (see `_spread`). compute returns a JSON-like tree."""
    rng = np.random.default_rng(seed)
    base = compute(None)
    return base, _spread(base, [compute(nudge(rng)) for _ in range(probes)], "", sets)


def compare(got, want, spread, *, floor_rel: float = 1e3 * EPS, sets: tuple[str, ...] = (),
            out: Comparison | None = None, path: str = "") -> Comparison:
    """Compare today's output got with its pin want, each number within SAFETY x its nudged spread
    (the tree of `spread_of`, made from got's computation) plus floor_rel relative; arrays
    normwise; lists named in sets order-free; everything else exactly, unless a nudge changed it."""
    out = out if out is not None else Comparison()
    fixed = not (isinstance(spread, tuple) and spread[0] == "fixed" and not spread[1])
    if isinstance(want, dict):
        if not isinstance(got, dict) or set(got) != set(want):
            if fixed:
                out.mismatches.append(f"{path}: keys {sorted(got) if isinstance(got, dict) else got!r} != "
                                      f"{sorted(want)}")
            return out
        for k in want:
            sub = spread.get(k) if isinstance(spread, dict) else spread
            compare(got[k], want[k], sub, floor_rel=floor_rel, sets=sets, out=out, path=f"{path}/{k}")
        return out
    if _numeric_list(want) and isinstance(spread, tuple) and spread[0] == "array":
        g = _match(got, want) if _is_set(path, sets) and isinstance(got, list) else got
        if not _numeric_list(g) or len(_flat(g)) != len(_flat(want)) or len(g) != len(want):
            out.mismatches.append(f"{path}: {got!r} != {want!r}")
            return out
        gf, wf = np.array(_flat(g)), np.array(_flat(want))
        tol = SAFETY * spread[1] + floor_rel * float(np.max(np.abs(wf)))
        i = int(np.argmax(np.abs(gf - wf)))
        out.ratio(float(gf[i]), float(wf[i]), tol, f"{path}{{{i}}}")
        return out
    if isinstance(want, list) and isinstance(spread, list):
        if not isinstance(got, list) or len(got) != len(want):
            out.mismatches.append(f"{path}: {got!r} != {want!r}")
            return out
        g = _match(got, want) if _is_set(path, sets) else got
        for i, (gi, wi) in enumerate(zip(g, want, strict=True)):
            compare(gi, wi, spread[i], floor_rel=floor_rel, sets=sets, out=out, path=f"{path}[{i}]")
        return out
    w, g = _as_float(want), _as_float(got)
    if isinstance(spread, float) and _is_number(w) and _is_number(g):
        out.ratio(float(g), float(w), SAFETY * spread + floor_rel * abs(float(w)), path)
        return out
    if fixed and got != want:
        out.mismatches.append(f"{path}: {got!r} != {want!r}")
    return out
