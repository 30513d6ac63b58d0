"""The background rate from a searcher's own readings: a low quantile, corrected for Poisson noise.

A reading is ``counts * 60 / dwell_s`` CPM with ``counts ~ Poisson(rate * dwell_s / 60)``. Over a site the
readings are background plus a source term that is small almost everywhere, so a low quantile ``Q`` of
them sits near the background ``B`` less the noise: ``Q ~ B + z_q * sqrt(B * 60 / dwell_s)`` (normal
approximation, ``z_q`` the standard normal quantile, negative for q < 0.5). Solving for ``B`` removes the
bias that a plain low quantile (or a running minimum) has: at 600 CPM and a 1 s dwell the 25% quantile of
the readings is about 470 CPM, the corrected estimate about 600. With no counts at all (0 CPM readings,
the paper's 20 CPM background at 1 s gives 0.33 counts per reading) it returns ``z_q^2 * 60 / dwell_s``
(27 CPM at q = 0.25, 1 s): the rate that such a quantile cannot tell from zero.

Units: CPM, s. No MuJoCo, no RL; used by the env's background-relative speed rule and by ``gradient``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from statistics import NormalDist

import numpy as np

__all__ = ["background_cpm", "reading_sigma_cpm"]


def background_cpm(
    readings_cpm: Sequence[float] | np.ndarray, dwell_s: float = 1.0, quantile: float = 0.25
) -> float:
    """Estimated background rate (CPM) from readings (CPM), or 0.0 when there are none.

    Args:
        readings_cpm: the readings so far, CPM.
        dwell_s: the dwell of one reading, s.
        quantile: the low quantile used, in (0, 1).
    """
    if not 0.0 < quantile < 1.0:
        raise ValueError(f"quantile must lie in (0, 1), got {quantile!r}")
    if not dwell_s > 0:
        raise ValueError(f"dwell_s must be > 0 s, got {dwell_s!r}")
    r = np.asarray(readings_cpm, dtype=float).reshape(-1)
    if r.size == 0:
        return 0.0
    q = float(np.quantile(r, quantile))
    k = 60.0 / dwell_s  # CPM per count
    z = NormalDist().inv_cdf(quantile)
    root = (-z * math.sqrt(k) + math.sqrt(z * z * k + 4.0 * max(q, 0.0))) / 2.0
    return root * root


def reading_sigma_cpm(rate_cpm: float, dwell_s: float = 1.0, n: int = 1) -> float:
    """Standard deviation (CPM) of the mean of ``n`` readings at a true rate ``rate_cpm`` (Poisson)."""
    return math.sqrt(max(rate_cpm, 0.0) * 60.0 / dwell_s / max(n, 1))
