"""The frequency-domain margins of one loop L(s): the grid, gain/phase/delay margins over every
crossover, the disk margin, Bode data, and the simultaneous (MIMO) disk margin with its μ upper
bound. Pure numerics on loop-gain functions: nothing here knows a vehicle or a controller
(`quadsim.analysis` describes the definitions)."""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
from scipy.optimize import brentq

W_MIN_RPS = 1e-2
"""The bottom of the frequency grid [rad/s]."""
W_MAX_RPS = 1e4
"""The top of the default frequency grid [rad/s] (extended by decades while |L| > 1 there)."""
W_POINTS = 2000
"""Points of the default grid, log-spaced from W_MIN_RPS to W_MAX_RPS."""


W_TOP_LIMIT_RPS = 1e9
"""The grid is extended upwards at most to here [rad/s]."""


_PER_DECADE = W_POINTS / math.log10(W_MAX_RPS / W_MIN_RPS)


_REFINE = 2  # phase crossovers refined per sign of their margin (the best by the grid estimate)


LoopFn = Callable[[np.ndarray], np.ndarray]
"""A loop gain: L(s) evaluated elementwise on a complex array s of any shape."""


def frequency_grid(L: LoopFn | None = None, w_min: float = W_MIN_RPS, w_max: float = W_MAX_RPS,
                   points: int = W_POINTS, *, at: Callable[[float], complex] | None = None,
                   top: float | None = None) -> np.ndarray:
    """The log grid [rad/s] of the margins; with L (or at: ω -> L(jω)), extended by decades (same
    density) while |L(jω)| > 1 at the top, up to W_TOP_LIMIT_RPS (a crossover above the default
    range); top: the grid's top, given (a whole number of decades above w_max)."""
    if top is None:
        top = _grid_top(L, at, w_max)
    n = points if top == w_max else int(round(points + _PER_DECADE * math.log10(top / w_max)))
    return np.logspace(math.log10(w_min), math.log10(top), n)


def _grid_top(L: LoopFn | None, at: Callable[[float], complex] | None = None, w_max: float = W_MAX_RPS) -> float:
    """The top of `frequency_grid(L, at=at)`: w_max times the decades while |L| > 1 there."""
    top = w_max
    if L is not None or at is not None:
        if at is not None:
            f = at
        else:
            assert L is not None
            f = _scalar(L)
        while top < W_TOP_LIMIT_RPS and abs(f(top)) > 1.0:
            top *= 10.0
    return top


def _scalar(L: LoopFn) -> Callable[[float], complex]:
    return lambda w: complex(np.asarray(L(np.array([1j * w])))[0])


def _memo(f: Callable[[float], complex]) -> Callable[[float], complex]:
    """f remembered per frequency: the sign checks, the root finder's end points and the margin at
    the root it returns evaluate the same few frequencies."""
    seen: dict[float, complex] = {}

    def g(x: float) -> complex:
        x = float(x)
        v = seen.get(x)
        if v is None:
            v = seen[x] = f(x)
        return v

    return g


def margins(L: LoopFn, w: np.ndarray | None = None, *, Lw: np.ndarray | None = None,
            at: Callable[[float], complex] | None = None) -> dict:
    """Stability margins of the loop L (a function of complex s, vectorised; negative feedback 1 + L).

    Conventions: module docstring.

    Parameters
    ----------
    L : callable
        s (complex array) -> L(s), vectorised.
    w : (N,) array_like or None, default None
        The frequency grid [rad/s] (None: `frequency_grid(L)`).
    Lw : (N,) complex array or None, default None
        L(jw) on the grid, if known.
    at : callable or None, default None
        ω -> L(jω) for one frequency (None: through L), for the root finder.

    Returns
    -------
    dict
        {"gm_db", "gm_low_db", "pm_deg", "wc_rps", "wpc_rps", "dm_s"}: gain margin [dB] (and the
        lower one), phase margin [deg], gain and phase crossover frequencies [rad/s], delay
        margin [s]; inf / nan where a crossover does not exist.

    Examples
    --------
    >>> from quadsim.analysis import margins
    >>> m = margins(lambda s: 10.0 / (s * (s + 1.0)))
    >>> round(m["pm_deg"], 2), round(m["wc_rps"], 3), round(m["dm_s"], 3), m["gm_db"]
    (17.96, 3.084, 0.102, inf)
    """
    if w is None:
        w = frequency_grid(L)
    w = np.asarray(w, dtype=float)
    Lw = L(1j * w) if Lw is None else np.asarray(Lw)
    f = _memo(_scalar(L) if at is None else at)
    with np.errstate(divide="ignore", invalid="ignore"):
        lm = np.log(np.abs(Lw))
        im = Lw.imag / np.abs(Lw)
    # gain crossovers: |L| = 1
    wcs, pms = [], []
    for i in np.nonzero(np.diff(np.sign(lm)) != 0)[0]:
        if np.isfinite(lm[i]) and np.isfinite(lm[i + 1]) and (abs(f(w[i])) - 1.0) * (abs(f(w[i + 1])) - 1.0) < 0:
            wc = brentq(lambda x: math.log(abs(f(x))), w[i], w[i + 1], xtol=1e-12, rtol=1e-12)
            wcs.append(wc)
            pms.append(math.degrees(np.angle(-f(wc))))
    # phase crossovers: L real and negative; refined: the few best candidates of each sign by
    # their grid estimate (a delayed loop far above its bandwidth crosses in every grid interval)
    idx = np.nonzero((np.diff(np.sign(im)) != 0) & np.isfinite(im[:-1]) & np.isfinite(im[1:])
                     & (Lw.real[:-1] + Lw.real[1:] < 0.0))[0]
    with np.errstate(divide="ignore"):
        est = -10.0 * np.log10(np.abs(Lw[idx]) * np.abs(Lw[idx + 1]))
    pos, neg = idx[est > 0.0], idx[est <= 0.0]
    pick = np.r_[pos[np.argsort(est[est > 0.0])[:_REFINE]], neg[np.argsort(-est[est <= 0.0])[:_REFINE]]]
    wps, gms = [], []

    def unit_imag(x):
        v = f(x)
        return v.imag / abs(v)

    for i in np.sort(pick):
        if unit_imag(w[i]) * unit_imag(w[i + 1]) >= 0.0:  # the grid's sign change was round-off
            continue
        wp = brentq(unit_imag, w[i], w[i + 1], xtol=1e-12, rtol=1e-12)
        v = f(wp)
        if v.real < 0.0:
            wps.append(wp)
            gms.append(-20.0 * math.log10(abs(v)) if v != 0 else math.inf)
    disk = disk_margin_of(Lw, w)
    out_lists = {"crossovers": tuple((float(x), float(y)) for x, y in zip(wcs, pms, strict=True)),
                 "phase_crossovers": tuple(sorted((float(x), float(y)) for x, y in zip(wps, gms, strict=True)))}
    if pms:
        k = int(np.argmin(pms))
        pm, wc = pms[k], wcs[k]
        dm = 0.0 if min(pms) <= 0.0 else min(math.radians(p) / x for p, x in zip(pms, wcs, strict=True))
    elif np.abs(Lw[-1]) > 1.0:  # the crossover lies above the grid: unknown
        pm, wc, dm = math.nan, math.nan, math.nan
    else:
        pm, wc, dm = math.inf, math.nan, math.inf
    gm, wp, gm_low = math.inf, math.nan, -math.inf
    if gms:
        g = np.asarray(gms)
        k = int(np.argmin(np.where(g > 0.0, g, np.inf))) if np.any(g > 0.0) else int(np.argmax(g))
        gm, wp = gms[k], wps[k]
        if np.any(g < 0.0):
            gm_low = float(np.max(g[g < 0.0]))
    dm_w = math.nan
    if pms and min(pms) > 0.0:
        dm_w = min(zip(pms, wcs, strict=True), key=lambda t: math.radians(t[0]) / t[1])[1]
    elif pms:
        dm_w = wcs[int(np.argmin(pms))]
    return {"gm_db": float(gm), "gm_low_db": gm_low, "pm_deg": float(pm), "wc_rps": float(wc),
            "wpc_rps": float(wp), "dm_s": float(dm), "dm_w_rps": float(dm_w), **out_lists, **disk}


def disk_margin_of(Lw: np.ndarray, w: np.ndarray | None = None) -> dict:
    """The balanced (skew σ = 0) disk margin of a SISO loop from its frequency response L(jω).

    α = min over ω of 1/|S − 1/2| = min 2·|1 + L|/|1 − L| (S = 1/(1 + L)): the loop stays stable
    for every gain change f in the disk (1 − α/2)/(1 + α/2) ≤ |f|, |f| ≤ (1 + α/2)/(1 − α/2),
    which gives disk_gm_db = 20·log10((2 + α)/(2 − α)) (inf for α ≥ 2) and
    disk_pm_deg = 2·atan(α/2) [deg] (90° for α ≥ 2). The formula of python-control's
    `disk_margins` (SISO, σ = 0), which takes only rational systems: here on a frequency response
    with the exact delays. Blight, Dailey, Gangsaas (1994); Seiler, Packard, Gahinet (2020), eq. 12.
    The margin presumes a stable closed loop (the caller's `stable`).

    Returns {"disk_margin", "disk_gm_db", "disk_pm_deg", "disk_w_rps"} (the last: the worst ω).

    Examples
    --------
    >>> import numpy as np
    >>> from quadsim.analysis import disk_margin_of
    >>> w = np.logspace(-3, 3, 20001)
    >>> d = disk_margin_of(2.0 / (1j * w), w)   # L = k/s: α = 2·min |jω + k|/|jω − k| = 2
    >>> round(d["disk_margin"], 6), d["disk_gm_db"], d["disk_pm_deg"]
    (2.0, inf, 90.0)
    """
    Lw = np.asarray(Lw, dtype=complex)
    with np.errstate(divide="ignore", invalid="ignore"):
        a = 2.0 * np.abs(1.0 + Lw) / np.abs(1.0 - Lw)
    a = np.where(np.isnan(a), np.inf, a)
    if not a.size:
        return {"disk_margin": math.inf, "disk_gm_db": math.inf, "disk_pm_deg": math.inf, "disk_w_rps": math.nan}
    k = int(np.argmin(a))
    return {**_disk_numbers(float(a[k])), "disk_w_rps": float(w[k]) if w is not None else math.nan}


def _disk_numbers(alpha: float) -> dict:
    """(α, disk GM [dB], disk PM [deg]) of a balanced disk margin α."""
    gm = 20.0 * math.log10((2.0 + alpha) / (2.0 - alpha)) if alpha < 2.0 else math.inf
    pm = math.degrees(2.0 * math.atan(alpha / 2.0)) if alpha < 2.0 else 90.0
    return {"disk_margin": alpha, "disk_gm_db": gm, "disk_pm_deg": pm}


def bode_of(L: LoopFn, w: np.ndarray | None = None, *, w_ref: float | None = None):
    """(w [rad/s], |L| [dB], phase [deg]) of L on w (default: the margins' grid). The phase is
    unwrapped and shifted by whole turns so that at w_ref (a gain crossover: PM = phase + 180°
    there) it lies in (−360°, 0]; without w_ref the first point lies in (−270°, 90°]."""
    w = frequency_grid(L) if w is None else np.asarray(w, dtype=float)
    Lw = L(1j * w)
    with np.errstate(divide="ignore"):
        mag = 20.0 * np.log10(np.abs(Lw))
    ph = np.degrees(np.unwrap(np.angle(Lw)))
    if len(ph):
        if w_ref is not None and math.isfinite(w_ref) and w[0] <= w_ref <= w[-1]:
            p_ref = float(np.interp(math.log(w_ref), np.log(w), ph))
            ph -= 360.0 * math.ceil(p_ref / 360.0)
        elif not -270.0 < ph[0] <= 90.0:
            ph -= 360.0 * math.floor((ph[0] + 270.0) / 360.0)
    return w, mag, ph


def _mu_upper(M: np.ndarray) -> np.ndarray:
    """An upper bound of the structured singular value μ(M) for diagonal complex scalar
    uncertainty, per frequency (M (N, n, n)): min over positive diagonal D of σ̄(D·M·D⁻¹), D from
    the Perron vector of |M| (Safonov's scaling), then refined by Nelder–Mead at the worst few
    frequencies; every value is a valid bound (μ ≤ σ̄(D·M·D⁻¹) for any D). Where M is diagonal the
    bound is μ itself, max |M_ii|, with no scaling to search.

    The Perron vectors are those of 30 power iterations from ones, x ∝ A³⁰·1 and
    y ∝ (Aᵀ)³⁰·1 = (A³⁰)ᵀ·1 for A = |M| + ε, the power formed by four squarings and three
    products of A scaled by its largest entry (so no power overflows): 7 batched products
    instead of 60 matrix-vector ones, in nonnegative arithmetic (no cancellation), so the same D
    to a few ulps (D is free of a scalar per frequency). σ̄ is √λ_max(Mₛᴴ·Mₛ) (`_lambda_max`:
    the batched SVD's value to a few ulps, 4-8× faster than np.linalg.eigvalsh on the nearly
    diagonal S of the hover loops)."""
    N, n = M.shape[0], M.shape[-1]
    ub = np.empty(N)
    diagonal = _diagonal(M)  # there (the PD's and SE(3)'s decoupled channels) μ = σ̄ = max |M_ii| for every D
    ub[diagonal] = np.abs(np.diagonal(M[diagonal], axis1=1, axis2=2)).max(axis=1, initial=0.0)
    rest = np.nonzero(~diagonal)[0]
    Mr = M if len(rest) == N else M[rest]
    # (few large temporaries, reused: a fresh page costs more than the arithmetic on it)
    A1 = np.abs(Mr)
    A1 += 1e-12
    A1 /= _max_entry(A1)[:, None, None]  # entries in (0, 1]: A³⁰ ≤ n²⁹
    A2 = A1 @ A1
    A4 = A2 @ A2
    A8 = A4 @ A4
    A6 = np.matmul(A4, A2, out=A1)
    A14 = np.matmul(A8, A6, out=A2)
    A16 = np.matmul(A8, A8, out=A4)
    P = np.matmul(A16, A14, out=A8)  # A³⁰ = A¹⁶·(A⁸·(A⁴·A²))
    x, y = P[:, :, 0], P[:, 0, :]  # its row and column sums (explicit: a reduction over a short axis is slow)
    for j in range(1, n):
        x, y = x + P[:, :, j], y + P[:, j, :]
    d = np.sqrt((y + 1e-300) / (x + 1e-300))
    del A2, A4, A8, A6, A14, A16, P, x, y  # their memory for what follows
    Ms = Mr * np.divide(d[:, :, None], d[:, None, :], out=A1)
    del A1
    ub[rest] = np.sqrt(np.maximum(_lambda_max(np.matmul(np.swapaxes(np.conj(Ms), 1, 2), Ms)), 0.0))
    del Ms
    for k in np.argsort(-ub)[:2]:
        if diagonal[k]:  # no scaling lowers it
            continue
        dk = d[np.searchsorted(rest, k)]

        def f(ld, k=k):  # σ̄: the largest singular value, as np.linalg.norm(·, 2) gives it, without its wrapper
            dd = np.exp(np.concatenate(([0.0], ld)))
            return float(np.linalg.svd(dd[:, None] * M[k] / dd[None, :], compute_uv=False)[0])
        ub[k] = min(ub[k], _nelder_mead(f, np.log(dk[1:] / dk[0]), xatol=1e-4, fatol=1e-8, maxiter=60 * n))
    return ub


def _nelder_mead(f: Callable[[np.ndarray], float], x0: np.ndarray, *, xatol: float, fatol: float,
                 maxiter: int) -> float:
    """min f of `scipy.optimize.minimize(f, x0, method="Nelder-Mead", options={"xatol": xatol,
    "fatol": fatol, "maxiter": maxiter}).fun`, step for step (scipy's `_minimize_neldermead`
    without bounds, adaptive steps or a callback: the same simplex, the same comparisons, the same
    value), without its per-call validation and wrappers (most of its time on a 3-dimensional f)."""
    x0 = np.asarray(x0, dtype=float).ravel()
    N = len(x0)
    rho, chi, psi, sigma = 1, 2, 0.5, 0.5
    sim = np.empty((N + 1, N))
    sim[0] = x0
    for k in range(N):
        y = np.array(x0, copy=True)
        y[k] = (1 + 0.05) * y[k] if y[k] != 0 else 0.00025
        sim[k + 1] = y
    fsim = np.full((N + 1,), np.inf)
    for k in range(N + 1):
        fsim[k] = f(sim[k].copy())
    for _ in range(2):  # scipy sorts twice
        ind = np.argsort(fsim)
        sim, fsim = np.take(sim, ind, 0), np.take(fsim, ind, 0)
    iterations = 1
    while iterations < maxiter:
        if np.max(np.abs(sim[1:] - sim[0])) <= xatol and np.max(np.abs(fsim[0] - fsim[1:])) <= fatol:
            break
        xbar = np.add.reduce(sim[:-1], 0) / N
        xr = (1 + rho) * xbar - rho * sim[-1]
        fxr = f(xr)
        if fxr < fsim[0]:
            xe = (1 + rho * chi) * xbar - rho * chi * sim[-1]
            fxe = f(xe)
            sim[-1], fsim[-1] = (xe, fxe) if fxe < fxr else (xr, fxr)
        elif fxr < fsim[-2]:
            sim[-1], fsim[-1] = xr, fxr
        else:
            shrink = False
            if fxr < fsim[-1]:  # outside contraction
                xc = (1 + psi * rho) * xbar - psi * rho * sim[-1]
                fxc = f(xc)
                if fxc <= fxr:
                    sim[-1], fsim[-1] = xc, fxc
                else:
                    shrink = True
            else:  # inside contraction
                xcc = (1 - psi) * xbar + psi * sim[-1]
                fxcc = f(xcc)
                if fxcc < fsim[-1]:
                    sim[-1], fsim[-1] = xcc, fxcc
                else:
                    shrink = True
            if shrink:
                for j in range(1, N + 1):
                    sim[j] = sim[0] + sigma * (sim[j] - sim[0])
                    fsim[j] = f(sim[j].copy())
        iterations += 1
        ind = np.argsort(fsim)
        sim, fsim = np.take(sim, ind, 0), np.take(fsim, ind, 0)
    return float(np.min(fsim))


_JACOBI_TOL = 2.0 ** -54  # off-diagonal Frobenius norm / largest diagonal entry below which λ_max is that entry


def _lambda_max(G: np.ndarray, max_sweeps: int = 10) -> np.ndarray:
    """The largest eigenvalue of each Hermitian matrix of G (N, n, n), by cyclic Jacobi rotations
    (complex: a phase, then a real rotation), vectorised over the matrices, the entries held as
    separate vectors (the diagonal and the upper triangle). A matrix is done when the Frobenius
    norm of its off-diagonal part is at most 2⁻⁵⁴ of its largest diagonal entry: λ_max is then that
    entry to within half an ulp (Weyl's inequality), and the rotations, each orthogonal, keep the
    eigenvalues to a few ulps: np.linalg.eigvalsh's λ_max to a few ulps. A (nearly) diagonal
    matrix, as the hover loops' sensitivity is (decoupled channels; the LQR's cross terms at
    round-off), takes no or one sweep; any matrix not done after max_sweeps goes to
    np.linalg.eigvalsh."""
    N, n = G.shape[0], G.shape[-1]
    pairs = [(p, q) for p in range(n - 1) for q in range(p + 1, n)]
    dg = [G[:, i, i].real.copy() for i in range(n)]
    off = {pq: G[:, pq[0], pq[1]].copy() for pq in pairs}
    out = np.empty(N)
    idx = np.arange(N)
    for sweep in range(max_sweeps + 1):
        dmax = dg[0]
        for v in dg[1:]:
            dmax = np.maximum(dmax, v)
        e2 = np.zeros(len(idx))
        for v in off.values():
            e2 = e2 + (v.real * v.real + v.imag * v.imag)
        done = 2.0 * e2 <= (_JACOBI_TOL * dmax) ** 2
        out[idx[done]] = dmax[done]
        if done.all():
            return out
        keep = ~done
        if sweep == max_sweeps:
            out[idx[keep]] = np.linalg.eigvalsh(G[idx[keep]])[:, -1]
            return out
        idx = idx[keep]
        dg = [v[keep] for v in dg]
        off = {k: v[keep] for k, v in off.items()}
        for p, q in pairs:  # zero G_pq: G ← Jᴴ·G·J, J = diag(1, e^{−iφ})·[[c, s], [−s, c]] on (p, q)
            g = off[(p, q)]
            r = np.abs(g)
            nz = r > 0.0
            rs = np.where(nz, r, 1.0)
            e = g / rs  # e^{iφ}
            a, b = dg[p], dg[q]
            zeta = (b - a) / (2.0 * rs)
            t = np.where(nz, np.copysign(1.0, zeta) / (np.abs(zeta) + np.sqrt(1.0 + zeta * zeta)), 0.0)
            c = 1.0 / np.sqrt(1.0 + t * t)
            s = t * c
            dg[p], dg[q] = a - t * r, b + t * r
            off[(p, q)] = np.zeros_like(g)
            se, ce = s * e, c * e
            for k in range(n):  # rows p and q: G_pk ← c·G_pk − s·e^{iφ}·G_qk, G_qk ← s·G_pk + c·e^{iφ}·G_qk
                if k in (p, q):
                    continue
                x = off[(p, k)] if p < k else np.conj(off[(k, p)])
                y = off[(q, k)] if q < k else np.conj(off[(k, q)])
                xn, yn = c * x - se * y, s * x + ce * y
                if p < k:
                    off[(p, k)] = xn
                else:
                    off[(k, p)] = np.conj(xn)
                if q < k:
                    off[(q, k)] = yn
                else:
                    off[(k, q)] = np.conj(yn)
    return out


def _diagonal(M: np.ndarray) -> np.ndarray:
    """(N,) bool: which matrices of M (N, n, n) are diagonal (every off-diagonal entry zero)."""
    n = M.shape[-1]
    out = np.ones(M.shape[0], dtype=bool)
    for i in range(n):
        for j in range(n):
            if i != j:
                out &= M[:, i, j] == 0.0
    return out


def _max_entry(X: np.ndarray) -> np.ndarray:
    """The largest entry of each matrix of X (N, n, n) (explicit maxima: faster than a reduction
    over the two short axes)."""
    rows = X[:, 0, :]
    for i in range(1, X.shape[1]):
        rows = np.maximum(rows, X[:, i, :])
    m = rows[:, 0]
    for j in range(1, X.shape[2]):
        m = np.maximum(m, rows[:, j])
    return m


def simultaneous_disk_margin(Lw: np.ndarray, w: np.ndarray) -> dict:
    """Balanced (σ = 0) disk margins of a MIMO loop L(jω) (N, n, n) broken at n inputs.

    Loop at a time (the others closed): α_i = min over ω of 1/|S_ii − 1/2|, S = (I + L)⁻¹
    ([S]_ii = 1/(1 + L_i), L_i the channel's loop with the others closed). Simultaneous (an
    independent disk-shaped gain and phase change in every channel at once): α = 1/max over ω of
    μ_Δ(S − I/2), Δ diagonal complex; μ is bounded above by `_mu_upper` (python-control's
    `disk_margins` computes the same α by SLICOT's ab13md, which needs slycot), so α here is a
    guaranteed (lower) bound. The margin presumes a stable closed loop.

    Returns {"disk_margin", "disk_gm_db", "disk_pm_deg", "disk_w_rps", "per_input": [α_i...]}."""
    n = Lw.shape[-1]
    diagonal = _diagonal(Lw)  # decoupled channels: S = diag(1/(1 + L_ii))
    T = np.zeros_like(Lw, dtype=complex)
    if not diagonal.all():
        rest = ~diagonal
        T[rest] = np.linalg.inv(np.eye(n) + Lw[rest])  # S
    for i in range(n):
        T[diagonal, i, i] = 1.0 / (1.0 + Lw[diagonal, i, i])
        T[:, i, i] -= 0.5  # S − I/2, in place
    diag = np.abs(np.diagonal(T, axis1=1, axis2=2))  # (N, n)
    with np.errstate(divide="ignore"):
        per = [float(np.min(1.0 / diag[:, i])) for i in range(n)]
    mu = _mu_upper(T)
    k = int(np.argmax(mu))
    alpha = float(1.0 / mu[k]) if mu[k] > 0 else math.inf
    return {**_disk_numbers(alpha), "disk_w_rps": float(w[k]), "per_input": per}
