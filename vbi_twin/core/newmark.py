"""
Newmark constants: slightly dissipative, ``gamma = 0.505``, ``beta = (gamma + 1/2)^2 / 4``.

The average-acceleration rule (``gamma = 1/2``, ``beta = 1/4``) keeps the energy of every mode,
also of the modes far above what the time step resolves (the highest element-scale bending
modes of the deck lie at kHz, ``omega dt`` of 10 to 80 at dt = 1 ms).  Moving wheels do a
little net work on those modes at every crossing (the convective terms of the wheel
acceleration, see ``docs/numerics/long-runs.md``), so over thousands of crossings of an
undamped deck they grow without bound.  ``gamma`` slightly above 1/2 with this ``beta`` damps
the unresolved modes within a few steps (spectral radius about 0.99 per step at
``omega dt >> 1``) and adds to a resolved mode an algorithmic damping ratio of about
``(gamma - 1/2) omega dt / 2`` (5e-5 for the case study's first deck mode at dt = 1 ms);
the method stays unconditionally stable.
"""

from __future__ import annotations

import numpy as np

GAMMA = 0.505
BETA = (GAMMA + 0.5) ** 2 / 4.0


def constants(dt: float, beta: float = BETA, gamma: float = GAMMA) -> np.ndarray:
    """
    Return ``(a0, a1, a2, a3, a4, a5, dt, gamma)`` of the Newmark method for step ``dt`` (s).

    With ``u1`` the new displacement: ``a1_new = a0 (u1 - u) - a2 v - a3 a`` and the effective
    stiffness is ``K + a0 M + a1 C``.
    """
    return np.array([1.0 / (beta * dt * dt), gamma / (beta * dt), 1.0 / (beta * dt),
                     1.0 / (2.0 * beta) - 1.0, gamma / beta - 1.0,
                     dt / 2.0 * (gamma / beta - 2.0), dt, gamma])
