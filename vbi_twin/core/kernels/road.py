"""
The settled road: a piecewise-cubic surface term added to the profile (distressed approaches).

The term lives in the tail of the profile array ``prof`` (after its 5 entries), written by
:func:`vbi_twin.core.settlement.road_table`::

    prof[5]                n, the number of segments
    prof[6], prof[7]       r left of the first and right of the last breakpoint (m)
    prof[8 : 9 + n]        breakpoints x_0 < ... < x_n (m)
    then 4 n               coefficients (c0, c1, c2, c3) of r = c0 + c1 t + c2 t^2 + c3 t^3,
                           t = x - x_k (m) on segment k
    then n + 1             integral of r from x_0 to each breakpoint (m^2)

A profile of 5 entries has no settled road.  With a tyre patch ``prof[4] > 0`` the wheel sees
the moving average over the patch, from the integral.
"""

from __future__ import annotations

from vbi_twin.core.jit import kernel

#: Index of the first breakpoint in ``prof``.
HEAD = 8


@kernel
def road_raw(prof, x, deriv):
    """Settled road at ``x`` (m): integral (``deriv = -1``), value, slope or curvature."""
    n = int(prof[5])
    b = HEAD
    x0 = prof[b]
    xn = prof[b + n]
    c = b + n + 1
    cum = c + 4 * n
    if x < x0:
        if deriv == -1:
            return prof[6] * (x - x0)
        return prof[6] if deriv == 0 else 0.0
    if x >= xn:
        if deriv == -1:
            return prof[cum + n] + prof[7] * (x - xn)
        return prof[7] if deriv == 0 else 0.0
    lo = 0
    hi = n - 1
    while lo < hi:                      # last segment k with x_k <= x
        mid = (lo + hi + 1) // 2
        if prof[b + mid] <= x:
            lo = mid
        else:
            hi = mid - 1
    k = lo
    t = x - prof[b + k]
    c0 = prof[c + 4 * k]
    c1 = prof[c + 4 * k + 1]
    c2 = prof[c + 4 * k + 2]
    c3 = prof[c + 4 * k + 3]
    if deriv == -1:
        return prof[cum + k] + t * (c0 + t * (c1 / 2.0 + t * (c2 / 3.0 + t * c3 / 4.0)))
    if deriv == 0:
        return c0 + t * (c1 + t * (c2 + t * c3))
    if deriv == 1:
        return c1 + t * (2.0 * c2 + 3.0 * t * c3)
    return 2.0 * c2 + 6.0 * t * c3


@kernel(inline=True)
def settled_road(prof, x):
    """``(r, dr/dx, d2r/dx2)`` of the settled road at ``x`` (m); zeros without one."""
    if prof.shape[0] <= 5:
        return 0.0, 0.0, 0.0
    a = prof[4]
    if a <= 0.0:
        return road_raw(prof, x, 0), road_raw(prof, x, 1), road_raw(prof, x, 2)
    h = 0.5 * a
    return ((road_raw(prof, x + h, -1) - road_raw(prof, x - h, -1)) / a,
            (road_raw(prof, x + h, 0) - road_raw(prof, x - h, 0)) / a,
            (road_raw(prof, x + h, 1) - road_raw(prof, x - h, 1)) / a)
