"""Interval estimates the reports share (a module of its own: `report` and `eval_info` both use it)."""

from __future__ import annotations


def wilson_interval(k: int, n: int, confidence: float = 0.95) -> tuple[float, float]:
    """Wilson score interval of a success rate k / n (95 % by default); (0, 1) when n is 0.

    Unlike the normal approximation p +- z sqrt(p (1 - p) / n) it stays inside [0, 1] and is not
    zero-width at 0 / n or n / n: 10 / 10 gives (0.72, 1.0), not (1, 1). scipy's
    `binomtest(k, n).proportion_ci(method="wilson")`: exactly 0 (1) at k = 0 (k = n).
    """
    if n < 0 or not 0 <= k <= n:
        raise ValueError(f"need 0 <= k <= n, got k={k}, n={n}")
    if n == 0:
        return 0.0, 1.0
    from scipy.stats import binomtest  # here, not at the top: scipy.stats takes ~1 s to import

    ci = binomtest(k, n).proportion_ci(confidence_level=confidence, method="wilson")
    return float(ci.low), float(ci.high)
