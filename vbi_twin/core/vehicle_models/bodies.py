"""
Vehicles as rigid bodies: bounce and pitch of each body, hinges, axles on suspensions.

Coordinates
-----------
Positions ``x`` are offsets (m) behind the front axle.  Body ``b`` has the displacement
``z_b`` (m, up +, from static equilibrium) of its centre of mass ``x_b`` and the pitch
``theta_b`` (rad); a point ``x`` of the body moves by ``z_b + theta_b (x - x_b)`` (positive
``theta``: rear up, nose down).  The full coordinates ``p = (z_0, theta_0, z_1, theta_1, ...)``
are reduced by the hinges (a hinge at ``x_h`` joins body ``i`` to body ``i + 1``: the vertical
displacement is continuous there) to free coordinates ``q``: ``p = T q``, with ``q`` the bounce
and pitch of body 0 and the pitch of every later body.

Axle ``i`` is a suspension (``k_i``, ``c_i``) between the point ``x_i`` of its body, whose
displacement is ``y_i = (A q)_i`` with ``A = A_full T``, and its wheel, which follows the
surface ``s_i`` (no-jump contact).  The equations of motion in ``q``::

    M q'' + A^T C_s A q' + A^T K_s A q = A^T (K_s s + C_s s'),   M = T^T M_full T

and the contact force of axle ``i`` (N, compression +) is
``W_i + m_w,i s_i'' + k_i (s_i - y_i) + c_i (s_i' - y_i')`` with ``W_i`` its static load.

Walking beams (:mod:`vbi_twin.core.vehicle_models.beams`) replace the suspensions of their two
axles by one suspension at the pivot: the body is then held by its *supports*, the
suspensions of the axles on no beam and those of the beams, ``S q`` being the body
displacements at the supports (``S``: the rows of ``A`` of the axles on no beam and the body
map at each pivot).  On a fixed road (no-jump wheels, beams held by the road) the stiffness
is ``K = S^T K_s S``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Tuple

import numpy as np

from vbi_twin.core.errors import ConfigError
from vbi_twin.core.vehicle_models.beams import WalkingBeam


@dataclass(frozen=True)
class Body:
    """
    One rigid body.

    Attributes
    ----------
    mass : float
        Mass (kg), > 0.
    inertia : float
        Pitch moment of inertia about the centre of mass (kg m^2), > 0.
    x_cg : float
        Offset of the centre of mass behind the front axle (m).

    """

    mass: float
    inertia: float
    x_cg: float

    def __post_init__(self) -> None:
        if not self.mass > 0.0:
            raise ConfigError('vehicle.body.mass', self.mass, 'a positive mass (kg)')
        if not self.inertia > 0.0:
            raise ConfigError('vehicle.body.inertia', self.inertia,
                              'a positive pitch inertia (kg m^2)')


@dataclass(frozen=True)
class RigidVehicle:
    """
    Bodies joined by hinges, on axles with suspensions (module docstring).

    Attributes
    ----------
    bodies : tuple of Body
        Front to rear.
    hinges : tuple of float
        Offset (m) of the hinge joining body ``i`` to body ``i + 1`` (``len(bodies) - 1``).
    axle_body : tuple of int
        Body of each axle.
    offsets : tuple of float
        Axle offsets behind the front axle (m), non-decreasing.
    stiffness, damping : tuple of float
        Suspension ``k_i`` (N/m) and ``c_i`` (N s/m) of each axle.
    wheel_mass : tuple of float
        Unsprung mass of each axle (kg).
    beams : tuple of WalkingBeam
        Walking beams (their axles' ``stiffness`` and ``damping`` are not used).

    """

    bodies: Tuple[Body, ...]
    hinges: Tuple[float, ...]
    axle_body: Tuple[int, ...]
    offsets: Tuple[float, ...]
    stiffness: Tuple[float, ...]
    damping: Tuple[float, ...]
    wheel_mass: Tuple[float, ...]
    beams: Tuple[WalkingBeam, ...] = ()

    def __post_init__(self) -> None:
        nb, n = len(self.bodies), len(self.offsets)
        if len(self.hinges) != nb - 1:
            raise ConfigError('vehicle.hinge', self.hinges, f'{nb - 1} hinge(s) for {nb} bodies')
        for name in ('axle_body', 'stiffness', 'damping', 'wheel_mass'):
            if len(getattr(self, name)) != n:
                raise ConfigError(f'vehicle.{name}', getattr(self, name), f'{n} values')
        if any(b not in range(nb) for b in self.axle_body):
            raise ConfigError('vehicle.axle_body', self.axle_body, f'body indices 0..{nb - 1}')
        for i, xh in enumerate(self.hinges):
            ends = [(min(xs), max(xs)) for xs in (self._extent(i), self._extent(i + 1))]
            if not any(lo <= xh <= hi for lo, hi in ends):
                raise ConfigError('vehicle.hinge', xh,
                                  f'a point of body {i} or body {i + 1} (between '
                                  f'{min(e[0] for e in ends):g} and '
                                  f'{max(e[1] for e in ends):g} m)')
        self._check_beams()
        if self.n_free > n:
            raise ConfigError('vehicle.axles', n, f'at least {self.n_free} axles (one per '
                              'free bounce/pitch coordinate) on these bodies')
        if self.n_free > len(self._support_points()):
            raise ConfigError('vehicle.beam_axles', [i for b in self.beams for i in b.axles],
                              f'at least {self.n_free} supports (axles on no beam and walking '
                              'beams, one per free bounce/pitch coordinate) on these bodies')
        if np.linalg.matrix_rank(self.support_map()[0]) < self.n_free:
            raise ConfigError('vehicle.axles', self.offsets,
                              'axles that hold every body (a body on one axle pitches freely)')

    def _check_beams(self) -> None:
        """Refuse beams whose axles are not two consecutive axles of one body."""
        used = [i for bm in self.beams for i in bm.axles]
        if len(set(used)) != len(used) or any(i not in range(self.n_axles) for i in used):
            raise ConfigError('vehicle.beam_axles', used, 'pairs of consecutive axles, each '
                              'axle on one beam at most')
        for bm in self.beams:
            i, j = bm.axles
            if self.axle_body[i] != self.axle_body[j]:
                raise ConfigError('vehicle.beam_axles', [i, j],
                                  f'axles of one body (axle {i} is on body '
                                  f'{self.axle_body[i]}, axle {j} on body {self.axle_body[j]})')
            if not self.offsets[i] < bm.pivot < self.offsets[j]:
                raise ConfigError('vehicle.beam_pivots', bm.pivot,
                                  f'a pivot between the beam\'s axles ({self.offsets[i]:g} and '
                                  f'{self.offsets[j]:g} m, open)')

    def beam_of(self) -> Tuple[int, ...]:
        """Index of the beam of each axle (-1: on no beam)."""
        out = [-1] * self.n_axles
        for b, bm in enumerate(self.beams):
            for i in bm.axles:
                out[i] = b
        return tuple(out)

    def _support_points(self) -> list:
        """``(x, body, k, c, beam)`` of each support, in axle order (beam: index or -1)."""
        beam = self.beam_of()
        out = []
        for i, (x, b) in enumerate(zip(self.offsets, self.axle_body)):
            if beam[i] < 0:
                out.append((x, b, self.stiffness[i], self.damping[i], -1))
            elif self.beams[beam[i]].first == i:
                bm = self.beams[beam[i]]
                out.append((bm.pivot, b, bm.stiffness, bm.damping, beam[i]))
        return out

    def body_map(self, x: float, b: int) -> np.ndarray:
        """Return the row (n_free,) of the displacement of the point ``x`` of body ``b``."""
        full = np.zeros(2 * len(self.bodies))
        full[2 * b] = 1.0
        full[2 * b + 1] = x - self.bodies[b].x_cg
        return full @ self.constraint()

    def support_map(self) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
        """
        Return ``(S, k, c)``: the body displacements at the supports ``S q`` and their springs.

        A support is the suspension of an axle on no beam or that of a walking beam (at its
        pivot); without beams ``S = A``.
        """
        pts = self._support_points()
        s = np.array([self.body_map(x, b) for x, b, _, _, _ in pts]).reshape(len(pts), -1)
        return s, np.array([p[2] for p in pts]), np.array([p[3] for p in pts])

    def _extent(self, b: int) -> list:
        """Axle offsets, hinge offsets and the centre of mass of body ``b`` (m)."""
        xs = [x for x, ab in zip(self.offsets, self.axle_body) if ab == b]
        xs += [h for i, h in enumerate(self.hinges) if i in (b - 1, b)]
        return xs + [self.bodies[b].x_cg]

    @property
    def n_axles(self) -> int:
        """Number of axles."""
        return len(self.offsets)

    @property
    def n_free(self) -> int:
        """Number of free coordinates ``q`` (bounce and pitch of body 0, pitch of the rest)."""
        return len(self.bodies) + 1

    def constraint(self) -> np.ndarray:
        """Return ``T`` (2 n_bodies, n_free): full coordinates ``p = T q``."""
        nb = len(self.bodies)
        t = np.zeros((2 * nb, self.n_free))
        t[0, 0] = 1.0
        t[1, 1] = 1.0
        for b in range(1, nb):
            xh = self.hinges[b - 1]
            # z_b = (displacement of body b-1 at the hinge) - theta_b (x_h - x_b)
            t[2 * b] = t[2 * b - 2] + (xh - self.bodies[b - 1].x_cg) * t[2 * b - 1]
            t[2 * b, b + 1] -= xh - self.bodies[b].x_cg
            t[2 * b + 1, b + 1] = 1.0
        return t

    def axle_map(self) -> np.ndarray:
        """Return ``A`` (n_axles, n_free): body displacements above the axles ``y = A q``."""
        full = np.zeros((self.n_axles, 2 * len(self.bodies)))
        for i, (x, b) in enumerate(zip(self.offsets, self.axle_body)):
            full[i, 2 * b] = 1.0
            full[i, 2 * b + 1] = x - self.bodies[b].x_cg
        return full @ self.constraint()

    def mass_matrix(self) -> np.ndarray:
        """Return ``M = T^T M_full T`` (n_free, n_free) (kg, kg m, kg m^2)."""
        d = np.array([v for b in self.bodies for v in (b.mass, b.inertia)])
        t = self.constraint()
        return t.T @ (d[:, None] * t)

    def stiffness_matrix(self) -> np.ndarray:
        """Return ``K = S^T K_s S`` (n_free, n_free) of the suspensions on a fixed road."""
        return self._supports_matrix(1)

    def damping_matrix(self) -> np.ndarray:
        """Return ``C = S^T C_s S`` (n_free, n_free) of the suspensions on a fixed road."""
        return self._supports_matrix(2)

    def _supports_matrix(self, which: int) -> np.ndarray:
        """``S^T D S`` with ``D`` the supports' stiffness (``which`` 1) or damping (2)."""
        if not self.beams:
            a = self.axle_map()
            per_axle = self.stiffness if which == 1 else self.damping
            return a.T @ (np.asarray(per_axle)[:, None] * a)
        maps = self.support_map()
        s = maps[0]
        return s.T @ (maps[which][:, None] * s)

    def gravity_load(self, gravity: float) -> np.ndarray:
        """Generalized weight ``T^T (m_b g, 0, ...)`` (n_free,) (N, N m), downward +."""
        g = np.array([v for b in self.bodies for v in (b.mass * gravity, 0.0)])
        return self.constraint().T @ g

    def equilibrium_residual(self, suspension: np.ndarray, gravity: float) -> np.ndarray:
        """``A^T F - T^T G``: zero when the suspension forces ``F`` (N, up +) hold the bodies."""
        return self.axle_map().T @ np.asarray(suspension, dtype=float) \
            - self.gravity_load(gravity)

    def static_axle_loads(self, gravity: float) -> np.ndarray:
        """
        Return the static axle loads (N): suspension forces in equilibrium plus the wheels' weight.

        With as many supports as free coordinates (statically determinate: lever rule and
        hinge equilibrium) they are unique.  With more supports the split of the bodies'
        weight over the suspensions is set by the suspensions' preload; this returns the split
        of springs of equal free length (``K_s S q`` with ``K q = T^T G``).  A walking beam's
        support force plus the beam's weight goes to its two axles by the lever rule.
        """
        a, k, _ = self.support_map() if self.beams else (self.axle_map(), self.stiffness, None)
        if a.shape[0] == a.shape[1]:
            f = np.linalg.solve(a.T, self.gravity_load(gravity))
        else:
            q = np.linalg.solve(self.stiffness_matrix(), self.gravity_load(gravity))
            f = np.asarray(k) * (a @ q)
        if self.beams:
            f = self._axle_forces(f, gravity)
        return f + np.asarray(self.wheel_mass) * gravity

    def _axle_forces(self, support: np.ndarray, gravity: float) -> np.ndarray:
        """Per-axle loads above the wheels from the support forces (beams: lever rule)."""
        out = np.zeros(self.n_axles)
        for (_, _, _, _, b), fs in zip(self._support_points(), support):
            if b < 0:
                continue
            bm = self.beams[b]
            for i, lam in zip(bm.axles, bm.shares(self.offsets)):
                out[i] = lam * (fs + bm.mass * gravity)
        rest = [i for i, b in enumerate(self.beam_of()) if b < 0]
        out[rest] = [fs for (_, _, _, _, b), fs in zip(self._support_points(), support)
                     if b < 0]
        return out

    def frequencies(self) -> np.ndarray:
        """Return the undamped eigenfrequencies in Hz on a fixed road, ascending."""
        from scipy.linalg import eigh
        lam = eigh(self.stiffness_matrix(), self.mass_matrix(), eigvals_only=True)
        return np.sqrt(lam) / (2.0 * np.pi)
