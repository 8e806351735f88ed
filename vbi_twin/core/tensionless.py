"""
Crossings over slabs on tensionless foundations: the contact model and its coupled run.

A slab with ``soil.tensionless`` rests on its foundation under its self-weight (and on the
settled soil surface, when there is one): its static state ``w0`` and contact set at rest
come from :func:`vbi_twin.core.slab_static.tensionless_static`.  The run's structural state
is the displacement from ``w0``, as for a linear foundation.  Every step decides where each
slab touches the soil, iterating within the step until the contact set is stable, and
refactors only the slabs whose set changed (:mod:`vbi_twin.core.kernels.tensionless`).
While every point is in contact the matrices are exactly the linear model's, so a crossing
that never lifts a slab gives the linear crossing's numbers.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Dict, Optional, Sequence, Tuple

import numpy as np

from vbi_twin.core import kernels
from vbi_twin.core.drive_kept import kept_blocks, kept_iterated
from vbi_twin.core.errors import ConfigError
from vbi_twin.core.kernels import tensionless as tk
from vbi_twin.core.kernels import tensionless_loops as tloops
from vbi_twin.core.model import Model, StructuralModel
from vbi_twin.core.settlement import tensionless_inputs
from vbi_twin.core.slab_static import foundation_points, tensionless_static, uniform_load

#: Soil surface ``(u_s, du_s/dx)`` at the foundation points of a slab (m, -), by slab name.
SoilSurfaces = Dict[str, Tuple[np.ndarray, np.ndarray]]


@dataclass(frozen=True)
class ContactModel:
    """
    The tensionless slabs of a structural model, ready for the kernels.

    Attributes
    ----------
    names : tuple of str
        The tensionless slabs (``'slab1'``, ``'slab2'``), in road order.
    tl : tuple
        The fixed arrays of :mod:`vbi_twin.core.kernels.tensionless`.
    weights : ndarray (n_points,)
        Length (m) of foundation each point stands for.
    w0 : ndarray (n_free,)
        Static state at rest (m, rad) of the tensionless slabs (0 elsewhere).
    supported : ndarray (n_slabs,)
        Foundation length (m) of each slab (its length less its void).

    """

    names: Tuple[str, ...]
    tl: tuple
    weights: np.ndarray
    w0: np.ndarray
    supported: np.ndarray

    def state(self, u: np.ndarray) -> tuple:
        """Return the contact state ``st`` of the structural state ``u`` (a copy of arrays)."""
        mt0, ct0, kt0, ut0 = self.tl[10:14]
        active = np.zeros(self.weights.shape[0], dtype=np.bool_)
        tk.contact_flags(self.tl, np.asarray(u, dtype=float), active)
        st = (mt0.copy(), ct0.copy(), ut0.copy(), kt0.copy(), active,
              np.zeros_like(active), np.zeros(4, dtype=np.int64))
        return st

    def lengths(self, active: np.ndarray) -> np.ndarray:
        """Contact length (m) of each tensionless slab for the flags ``active``."""
        out = np.zeros(len(self.names))
        tk.contact_lengths(self.tl, self.weights, active, out)
        return out


@dataclass(frozen=True)
class ContactRun:
    """
    Contact of the tensionless slabs over a run.

    Attributes
    ----------
    names : tuple of str
        The tensionless slabs.
    lengths : ndarray (m + 1, n_slabs)
        Length (m) of each slab in contact with the soil; row 0 at the initial state.
    supported : ndarray (n_slabs,)
        Foundation length (m) of each slab (contact length at full contact).
    refactorizations : int
        Banded factorizations of a slab's effective matrix (contact set changed).
    passes : int
        Extra contact passes within steps (a set changed and the step was solved again).
    unsettled : int
        Steps whose contact set still changed after the last pass.

    """

    names: Tuple[str, ...]
    lengths: np.ndarray
    supported: np.ndarray
    refactorizations: int
    passes: int
    unsettled: int

    def summary(self) -> Dict[str, Any]:
        """Scalars for the crossing summary: minimum contact length per slab, counters."""
        out: Dict[str, Any] = {}
        for i, name in enumerate(self.names):
            out[f'{name}_contact_min_m'] = float(np.min(self.lengths[:, i]))
            out[f'{name}_contact_supported_m'] = float(self.supported[i])
        out['contact_refactorizations'] = int(self.refactorizations)
        out['contact_passes'] = int(self.passes)
        out['contact_unsettled_steps'] = int(self.unsettled)
        return out


def contact_model(sm: StructuralModel, gravity: float,
                  surfaces: Optional[SoilSurfaces] = None,
                  supports: Optional[Dict[str, Tuple[float, float]]] = None
                  ) -> Optional[ContactModel]:
    """
    Build the contact model of the tensionless slabs of ``sm`` (None if there are none).

    Parameters
    ----------
    sm : StructuralModel
        The structures; the slabs' specs say which are tensionless.
    gravity : float
        Acceleration of gravity (m/s^2) for the self-weight at rest.
    surfaces : dict, optional
        Soil surface of a slab (:data:`SoilSurfaces`); default 0 (no settlement).
    supports : dict, optional
        Displacements (m, up +) of a slab's two supports (first, last node), by slab name
        (:func:`~vbi_twin.core.slab_static.tensionless_static`); ``w0`` is then measured from
        the line between them.

    Raises
    ------
    ConfigError
        If a slab's effective matrix is not positive definite at rest.

    """
    asm = sm.asm
    idx = [i for i, s in enumerate(asm.specs) if s.tensionless and s.foundation is not None]
    if not idx:
        return None
    n = asm.n_free
    w0 = np.zeros(n)
    cols: Dict[str, list] = {k: [] for k in ('dofs', 'nw', 'gap', 'k', 'm', 'g', 'a0', 's', 'w')}
    ranges, ab, supported = [], [], []
    for si, i in enumerate(idx):
        spec = asm.specs[i]
        pts = foundation_points(asm, i)
        surf = (surfaces or {}).get(spec.name)
        us, dus = (np.zeros(pts.n), np.zeros(pts.n)) if surf is None else surf
        ends = (supports or {}).get(spec.name, (0.0, 0.0))
        st = tensionless_static(asm, i, uniform_load(asm, i, -spec.rho_a * gravity),
                                (us, dus) if surf is not None else None, supports=ends)
        line = st.support_line(pts.x, spec.length)
        us, dus = us - line, dus - (ends[1] - ends[0]) / spec.length
        w0 += st.u
        u_e = np.where(pts.dofs >= 0, st.u[np.maximum(pts.dofs, 0)], 0.0)
        w = np.einsum('pi,pi->p', pts.nw, u_e)
        dw = np.einsum('pi,pi->p', pts.dnw, u_e)
        fd = spec.foundation
        for p in range(pts.n):
            nw, dnw, wt = pts.nw[p], pts.dnw[p], pts.weight[p]
            cols['k'].append(wt * (fd.winkler * np.outer(nw, nw) + fd.shear * np.outer(dnw, dnw)))
            cols['m'].append(wt * fd.mass * np.outer(nw, nw))
            cols['g'].append(wt * (fd.winkler * nw * (w[p] - us[p])
                                   + fd.shear * dnw * (dw[p] - dus[p])))
        cols['dofs'].append(pts.dofs)
        cols['nw'].append(pts.nw)
        cols['gap'].append(us - w)
        cols['a0'].append(st.contact)
        cols['s'].append(np.full(pts.n, si, dtype=np.int64))
        cols['w'].append(pts.weight)
        ranges.append(asm.free_ranges[i])
        ab.append(sm.rayleigh[spec.name])
        supported.append(float(pts.weight.sum()))
    k_eff = asm.k_band + sm.nm[0] * asm.m_band + sm.nm[1] * sm.c_band
    tl = (np.concatenate(cols['dofs']).astype(np.int64), np.concatenate(cols['nw']),
          np.concatenate(cols['gap']), np.array(cols['k']), np.array(cols['m']),
          np.array(cols['g']), np.concatenate(cols['a0']).astype(np.bool_),
          np.array(ranges, dtype=np.int64), np.concatenate(cols['s']),
          np.array(ab, dtype=float), sm.m_kernel, sm.c_kernel,
          kernels.band_for_kernels(k_eff), sm.k_eff_kernel)
    names = tuple(asm.specs[i].name for i in idx)
    cm = ContactModel(names, tl, np.concatenate(cols['w']), w0, np.array(supported))
    return cm


_CACHE: Dict[int, Tuple[StructuralModel, float, ContactModel]] = {}


def contact_model_of(model: Model) -> Optional[ContactModel]:
    """
    Return the contact model of a built model (cached per structural model), or None.

    Settled slabs rest on their settled soil surface and supports
    (:func:`vbi_twin.core.settlement.tensionless_inputs`).
    """
    sm, g = model.structure, float(model.config.solver.gravity)
    if not any(s.tensionless for s in sm.asm.specs):
        return None
    hit = _CACHE.get(id(sm))
    if hit is not None and hit[0] is sm and hit[1] == g:
        return hit[2]
    cfg = model.config
    surfaces, supports = tensionless_inputs(sm.asm, [(cfg.slab_of(n), cfg.soil_of(n))
                                                     for n in (1, 2)])
    cm = contact_model(sm, g, surfaces, supports)
    if len(_CACHE) > 16:
        _CACHE.clear()
    _CACHE[id(sm)] = (sm, g, cm)
    return cm


def prepare(st: tuple, cm: ContactModel, nm: np.ndarray) -> None:
    """Set the matrices of ``st`` for its contact flags (slabs not in full contact)."""
    for s in range(len(cm.names)):
        if not tk.rebuild(cm.tl, st, s, nm):
            raise ConfigError('soil.tensionless', True,
                              f'a positive definite effective matrix of {cm.names[s]}')


def run_contact(model: Model, solver: Any, state: Tuple[np.ndarray, ...], f_hold: np.ndarray,
                k0: int, m: int, rec: tuple, outs: tuple, keep: Any = None) -> tuple:
    """
    Run ``m`` coupled steps with the tensionless slabs, with ``solver.coupling``'s scheme.

    Arguments as :func:`vbi_twin.core.drive.run_coupled` (``outs`` with row 0 the initial
    state; ``keep`` the snapshot keeper of :func:`~vbi_twin.core.drive.drive` or None).  The
    staggered scheme is the block scheme with one step per block.  Returns
    ``(steps_done, exchanges, ContactRun)``.
    """
    cm = contact_model_of(model)
    sm, pa, fleet = model.structure, model.profile, model.fleet
    asm, nm = sm.asm, sm.nm
    u, v, a, z = state
    st = cm.state(u)
    prepare(st, cm, nm)
    out_c = np.zeros((m + 1, len(cm.names)))
    out_c[0] = cm.lengths(st[4])
    common = (asm.geo, asm.edofs, pa.prof, pa.amp, pa.wn, pa.ph, pa.kinks, cm.tl, st, nm,
              np.ascontiguousarray(fleet.veh), np.ascontiguousarray(fleet.kin), u, v, a, z)
    if solver.coupling == 'iterated':
        done, ex = _iterated(common, solver, k0, m, cm, rec, outs, out_c, keep)
        if done:
            f_hold[:] = outs[1][done]
    elif keep is None:
        block = int(solver.block_steps) if solver.coupling == 'block' else 1
        done, ex = tloops.tl_run_block_steps(*common, f_hold, k0, m, block, cm.weights, *rec,
                                             *(o[1:] for o in outs), out_c[1:])
    else:
        block = int(solver.block_steps) if solver.coupling == 'block' else 1
        done, ex = _kept_blocks(common, block, f_hold, k0, m, cm, rec, outs, out_c, keep)
    stats = st[6]
    run = ContactRun(cm.names, out_c[:done + 1], cm.supported, int(stats[0]), int(stats[1]),
                     int(stats[2]))
    return int(done), int(ex), run


def _iterated(common: tuple, solver: Any, k0: int, m: int, cm: ContactModel, rec: tuple,
              outs: tuple, out_c: np.ndarray, keep: Any) -> Tuple[int, int]:
    """Run the iterated scheme: one compiled loop, or one step at a time keeping due states."""
    tol, max_it = float(solver.tolerance), int(solver.max_iterations)
    if keep is None:
        return tloops.tl_run_steps(*common, k0, m, tol, max_it, cm.weights, *rec,
                                   *(o[1:] for o in outs), out_c[1:])
    nm, kin, u, v, a, z = common[9], *common[11:]

    def step(r):
        return tloops.tl_run_steps(*common, k0 + r - 1, 1, tol, max_it, cm.weights, *rec,
                                   *(o[r:r + 1] for o in outs), out_c[r:r + 1])[1]

    return kept_iterated(common[:7], kin, float(nm[6]), (u, v, a, z), k0, m, outs, keep, step)


def _kept_blocks(common: tuple, block: int, f_hold: np.ndarray, k0: int, m: int,
                 cm: ContactModel, rec: tuple, outs: tuple, out_c: np.ndarray,
                 keep: Any) -> Tuple[int, int]:
    """Blocks one step at a time, keeping the due states (the snapshot path)."""
    geo, edofs, prof, amp, wn, ph, kinks, tl, st, nm, veh, kin, u, v, a, z = common
    n_free = u.shape[0]
    us, vs, cs = np.zeros((1, n_free)), np.zeros((1, n_free)), np.zeros((1, out_c.shape[1]))
    sc = tk.tl_scratch(n_free)

    def predict(xs, xds, xprev, f_hold, surfs):
        tloops.tl_predict_surfaces(geo, edofs, prof, amp, wn, ph, kinks, tl, st, nm, u, v, a,
                                   xs, xds, xprev, f_hold, surfs, sc)

    def step(x1, f1, r):
        ok = tloops.tl_structure_steps(geo, edofs, prof[4], tl, st, nm, u, v, a, x1, f1,
                                       cm.weights, us, vs, cs, sc)
        out_c[r] = cs[0]
        return ok >= 1

    return kept_blocks(kin, veh, nm, (u, v, a, z), block, f_hold, k0, m, rec, outs, keep,
                       predict, step)


def contact_columns(run: Optional[ContactRun], n: int) -> Sequence[Tuple[str, np.ndarray]]:
    """CSV columns ``(name_contact_m, lengths)`` of a run's contact (none without it)."""
    if run is None:
        return ()
    return tuple((f'{name}_contact_m', run.lengths[:n, i]) for i, name in enumerate(run.names))
