"""Fitting the paper's survey model (Eq. 18) to measured count rates by Poisson maximum likelihood.

The model of a reading at distance ``R`` from the source, behind obstacle ``j`` (or none)::

    rate(R) = K / (4 pi max(R, r_min)^2) * exp(-tau_j) + H_b        CPM

``K`` (CPM m^2) is the paper's ``Gamma A exp(sum mu_i m_i)`` lumped into one number, so ``K / (4 pi)`` is the
count rate at 1 m (the env's ``intensity_cpm``); ``H_b`` (CPM) is the background; ``tau_j = mu_j * m_j``
(dimensionless) is obstacle ``j``'s attenuation (mu times thickness), fitted only when some readings were
taken behind it.

A reading of ``cpm`` over ``dwell_s`` seconds is ``n = cpm * dwell_s / 60`` counts, Poisson with mean
``rate * dwell_s / 60``. The fit starts from weighted least squares on the rates (weights
``dwell / rate``), then runs Fisher scoring on the Poisson log-likelihood with step halving (the
likelihood is concave in (K, H_b) for fixed taus). Uncertainties are the inverse Fisher information at the
optimum; ``pearson_chi2_dof`` near 1 says the Poisson model explains the scatter (well above 1: extra
scatter, e.g. positioning error, that the standard errors do not include).

Pure numpy; knows nothing of MuJoCo, files or RL.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

FOUR_PI = 4.0 * math.pi
Z95 = 1.959963984540054  # two-sided 95% normal quantile


@dataclass(frozen=True)
class FieldFit:
    """The result of :func:`fit_survey_model`.

    Attributes:
        k_cpm_m2: K of Eq. 18, CPM m^2.
        background_cpm: H_b, CPM.
        attenuation: {obstacle label: tau = mu * thickness} for each fitted obstacle profile.
        names: parameter names in the order of ``cov``: ``"K"``, ``"H_b"``, then ``"tau:<label>"``.
        cov: covariance of the parameters (inverse Fisher information), in their units.
        used: boolean mask over the input rows: True where the row entered the fit.
        log_likelihood: Poisson log-likelihood at the optimum (without the constant log n! terms).
        pearson_chi2_dof: sum((n - mu)^2 / mu) / (rows used - parameters); ~1 for pure Poisson scatter.
        converged: whether the scoring iterations met the tolerance.
        iterations: scoring iterations run.
        r_min_m: the distance clamp used, m.
    """

    k_cpm_m2: float
    background_cpm: float
    attenuation: dict[str, float]
    names: tuple[str, ...]
    cov: np.ndarray
    used: np.ndarray
    log_likelihood: float
    pearson_chi2_dof: float
    converged: bool
    iterations: int
    r_min_m: float = 0.1
    notes: tuple[str, ...] = field(default=())

    @property
    def intensity_cpm(self) -> float:
        """K / (4 pi): the count rate at 1 m with nothing in between (the env's ``intensity_cpm``), CPM."""
        return self.k_cpm_m2 / FOUR_PI

    def se(self, name: str) -> float:
        """Standard error of parameter ``name`` (``"K"``, ``"H_b"``, ``"tau:<label>"``)."""
        i = self.names.index(name)
        return float(math.sqrt(max(self.cov[i, i], 0.0)))

    def value(self, name: str) -> float:
        if name == "K":
            return self.k_cpm_m2
        if name == "H_b":
            return self.background_cpm
        return self.attenuation[name.removeprefix("tau:")]

    def ci95(self, name: str) -> tuple[float, float]:
        """The 95% interval value +- 1.96 se (normal approximation)."""
        v, s = self.value(name), self.se(name)
        return v - Z95 * s, v + Z95 * s

    def predict(self, r_m: Sequence[float] | np.ndarray, tau: Sequence[float] | np.ndarray | float = 0.0):
        """Model rate (CPM) at distances ``r_m`` (m) behind optical depths ``tau``."""
        r = np.maximum(np.asarray(r_m, dtype=float), self.r_min_m)
        return self.k_cpm_m2 / (FOUR_PI * r * r) * np.exp(-np.asarray(tau, dtype=float)) + self.background_cpm

    def summary(self) -> str:
        lines = [
            f"K = {self.k_cpm_m2:.6g} +- {self.se('K'):.3g} CPM m^2 "
            f"(K/4pi = {self.intensity_cpm:.6g} +- {self.se('K') / FOUR_PI:.3g} CPM at 1 m)",
            f"H_b = {self.background_cpm:.4g} +- {self.se('H_b'):.3g} CPM",
        ]
        for label, tau in self.attenuation.items():
            lines.append(f"tau[{label}] = mu*thickness = {tau:.4g} +- {self.se('tau:' + label):.3g}")
        lines.append(
            f"{int(self.used.sum())} readings used, Pearson chi2/dof = {self.pearson_chi2_dof:.3f}, "
            f"{'converged' if self.converged else 'NOT converged'} in {self.iterations} iterations"
        )
        return "\n".join(lines + list(self.notes))


def _checked_inputs(r_m, cpm, dwell_s, profile, exclude, exclude_within_m):
    """The readings as arrays (distance m, CPM, dwell s), their profile labels ("" = unobstructed) and the
    mask of those the fit uses; ``ValueError`` on a bad input."""
    r = np.asarray(r_m, dtype=float).reshape(-1)
    x = np.asarray(cpm, dtype=float).reshape(-1)
    t = np.broadcast_to(np.asarray(dwell_s, dtype=float), r.shape).astype(float)
    if x.shape != r.shape:
        raise ValueError(f"r_m and cpm differ in length ({r.size} vs {x.size})")
    if not (np.all(np.isfinite(r)) and np.all(r >= 0)):
        raise ValueError("r_m must be finite and >= 0 m")
    if not (np.all(np.isfinite(x)) and np.all(x >= 0)):
        raise ValueError("cpm must be finite and >= 0")
    if not (np.all(np.isfinite(t)) and np.all(t > 0)):
        raise ValueError("dwell_s must be finite and > 0 s")
    labels = ["" if p in (None, "", "free") else str(p) for p in (profile or [""] * r.size)]
    if len(labels) != r.size:
        raise ValueError(f"profile has {len(labels)} entries for {r.size} readings")
    used = r >= float(exclude_within_m)
    if exclude is not None:
        ex = np.asarray(exclude, dtype=bool).reshape(-1)
        if ex.shape != r.shape:
            raise ValueError(f"exclude has {ex.size} entries for {r.size} readings")
        used &= ~ex
    return r, x, t, labels, used


def _start(a, xx, e, n, which, m):
    """Starting values: weighted least squares for (K, H_b) on the free rows; taus from the mean log ratio."""
    fa, fx, fe = a[which < 0], xx[which < 0], e[which < 0]
    w = fe / np.maximum(fx, 0.5 / fe)
    design = np.column_stack([fa, np.ones_like(fa)])
    k0, h0 = np.linalg.lstsq(design * np.sqrt(w)[:, None], fx * np.sqrt(w), rcond=None)[0]
    k0 = max(float(k0), 1e-9 * max(float(np.max(fx / fa)), 1.0))
    h0 = max(float(h0), 1e-3)
    taus = []
    for j in range(m):
        sel = which == j
        ratio = (np.sum(n[sel]) + 0.5) / np.sum(e[sel] * (k0 * a[sel] + h0))
        taus.append(max(-math.log(max(ratio, 1e-6)), 0.0))
    return k0, h0, taus


def fit_survey_model(
    r_m: Sequence[float] | np.ndarray,
    cpm: Sequence[float] | np.ndarray,
    dwell_s: Sequence[float] | np.ndarray | float,
    *,
    profile: Sequence[str] | None = None,
    exclude_within_m: float = 0.0,
    exclude: Sequence[bool] | np.ndarray | None = None,
    r_min_m: float = 0.1,
    max_iter: int = 100,
    tol: float = 1e-10,
) -> FieldFit:
    """Poisson maximum-likelihood fit of Eq. 18 (and per-obstacle attenuations) to survey readings.

    Args:
        r_m: source-detector distance of each reading, m.
        cpm: each reading, CPM (>= 0).
        dwell_s: counting time of each reading (or one for all), s (> 0).
        profile: per reading, ``""``/``"free"`` for an unobstructed reading, or the label of the one
            obstacle it was measured behind (its tau is then fitted); None = all free.
        exclude_within_m: readings closer than this to the source are left out (the paper: 1 m, its source
            was cased).
        exclude: per reading, True to leave it out (outliers chosen by hand).
        r_min_m: distance clamp, m.

    Raises:
        ValueError: bad inputs, or fewer than 2 free readings left to fit (K, H_b), or an obstacle with
            no readings left.
    """
    r, x, t, labels, used = _checked_inputs(r_m, cpm, dwell_s, profile, exclude, exclude_within_m)
    obstacles = sorted({lab for lab, u in zip(labels, used, strict=True) if lab and u})
    free = used & np.array([lab == "" for lab in labels])
    if int(free.sum()) < 2:
        raise ValueError(
            f"need at least 2 unobstructed readings beyond {exclude_within_m:g} m to fit K and H_b, got "
            f"{int(free.sum())}"
        )
    rr, xx, tt = r[used], x[used], t[used]
    lab_used = [lab for lab, u in zip(labels, used, strict=True) if u]
    which = np.array([obstacles.index(lab) if lab else -1 for lab in lab_used], dtype=int)
    rc = np.maximum(rr, float(r_min_m))
    a = 1.0 / (FOUR_PI * rc * rc)  # geometric factor, m^-2
    e = tt / 60.0  # exposure, minutes
    n = xx * e  # counts
    m = len(obstacles)

    k0, h0, taus = _start(a, xx, e, n, which, m)
    theta = np.array([k0, h0, *taus], dtype=float)

    def rates(th: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        att = np.ones_like(a)
        for j in range(m):
            att[which == j] = math.exp(-th[2 + j])
        lam = th[0] * a * att + th[1]
        jac = np.zeros((a.size, 2 + m))
        jac[:, 0] = a * att
        jac[:, 1] = 1.0
        for j in range(m):
            sel = which == j
            jac[sel, 2 + j] = -th[0] * a[sel] * att[sel]
        return lam, jac

    def loglik(lam: np.ndarray) -> float:
        return float(np.sum(n * np.log(e * lam) - e * lam))

    lam, jac = rates(theta)
    ll = loglik(lam)
    converged = False
    it = 0
    for it in range(1, max_iter + 1):  # noqa: B007
        wgt = e / lam
        fisher = jac.T @ (jac * wgt[:, None])
        grad = jac.T @ (n / lam - e)
        step = np.linalg.solve(fisher, grad)
        scale = 1.0
        while True:
            cand = theta + scale * step
            cand[1] = max(cand[1], 0.0)  # H_b >= 0
            cand[0] = max(cand[0], 1e-12)
            lam_c, jac_c = rates(cand)
            if np.all(lam_c > 0):
                ll_c = loglik(lam_c)
                if ll_c >= ll - 1e-12 * abs(ll) or scale < 1e-8:
                    break
            scale *= 0.5
            if scale < 1e-12:
                cand, lam_c, jac_c, ll_c = theta, lam, jac, ll
                break
        change = np.max(np.abs(cand - theta) / np.maximum(np.abs(theta), 1e-6))
        theta, lam, jac, ll = cand, lam_c, jac_c, ll_c
        if change < tol:
            converged = True
            break
    fisher = jac.T @ (jac * (e / lam)[:, None])
    cov = np.linalg.inv(fisher)
    dof = max(int(used.sum()) - (2 + m), 1)
    chi2 = float(np.sum((n - e * lam) ** 2 / (e * lam))) / dof
    notes = ()
    if theta[1] == 0.0:
        notes = ("H_b hit its bound 0; its standard error is not meaningful",)
    return FieldFit(
        k_cpm_m2=float(theta[0]),
        background_cpm=float(theta[1]),
        attenuation={lab: float(theta[2 + j]) for j, lab in enumerate(obstacles)},
        names=("K", "H_b", *(f"tau:{lab}" for lab in obstacles)),
        cov=cov,
        used=used,
        log_likelihood=ll,
        pearson_chi2_dof=chi2,
        converged=converged,
        iterations=it,
        r_min_m=float(r_min_m),
        notes=notes,
    )


def pearson_residuals(fit: FieldFit, r_m, cpm, dwell_s, profile: Sequence[str] | None = None) -> np.ndarray:
    """(n - mu) / sqrt(mu) per reading (counts), for every row (used or not); obstacle rows whose label
    was not fitted get NaN."""
    r = np.asarray(r_m, dtype=float).reshape(-1)
    e = np.broadcast_to(np.asarray(dwell_s, dtype=float), r.shape) / 60.0
    labels = ["" if p in (None, "", "free") else str(p) for p in (profile or [""] * r.size)]
    tau = np.array([0.0 if not lab else fit.attenuation.get(lab, math.nan) for lab in labels])
    mu = fit.predict(r, tau) * e
    return (np.asarray(cpm, dtype=float) * e - mu) / np.sqrt(mu)
