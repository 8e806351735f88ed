"""Element matrices against closed forms and invariants."""

import math

import numpy as np
import pytest

from vbi_twin.core import elements, kernels


def _rigid_modes(le, alpha=0.0):
    """Rigid-body motions (2 translations, 1 rotation) of a 2-node frame element, global DOFs."""
    c, s = math.cos(alpha), math.sin(alpha)
    xj, yj = le * c, le * s
    tx = np.array([1, 0, 0, 1, 0, 0.0])
    ty = np.array([0, 1, 0, 0, 1, 0.0])
    rot = np.array([0, 0, 1, -yj, xj, 1.0])  # small rotation about node i
    return tx, ty, rot


@pytest.mark.parametrize('alpha', [0.0, 0.3, -1.1])
def test_frame_stiffness_symmetric_and_rigid_body_free(alpha):
    k = elements.frame_stiffness(2.0e9, 3.0e8, 2.5, alpha)
    assert np.allclose(k, k.T)
    for mode in _rigid_modes(2.5, alpha):
        assert np.max(np.abs(k @ mode)) < 1e-6 * np.max(np.abs(k))
    lam = np.linalg.eigvalsh(k)
    assert np.sum(lam > 1e-6 * lam.max()) == 3  # axial + two bending deformation modes


def test_frame_rotation_preserves_energy():
    alpha = 0.4
    k0 = elements.frame_stiffness(1e9, 1e8, 3.0, 0.0)
    k1 = elements.frame_stiffness(1e9, 1e8, 3.0, alpha)
    t = elements.rotation(alpha)
    d_global = np.random.default_rng(1).normal(size=6)
    assert math.isclose(d_global @ k1 @ d_global, (t @ d_global) @ k0 @ (t @ d_global),
                        rel_tol=1e-12)


def test_consistent_mass_total_and_paper_eq5():
    rho_a, le = 4800.0, 2.5
    m = elements.frame_mass(rho_a, le)
    ones_w = np.array([0, 1, 0, 0, 1, 0.0])
    ones_u = np.array([1, 0, 0, 1, 0, 0.0])
    assert math.isclose(ones_w @ m @ ones_w, rho_a * le, rel_tol=1e-12)
    assert math.isclose(ones_u @ m @ ones_u, rho_a * le, rel_tol=1e-12)
    # paper Eq. 5 entries (bending block, factor rho A l)
    c = rho_a * le
    assert math.isclose(m[1, 1], c * 13 / 35)
    assert math.isclose(m[1, 2], c * 11 * le / 210)
    assert math.isclose(m[1, 4], c * 9 / 70)
    assert math.isclose(m[1, 5], -c * 13 * le / 420)
    assert math.isclose(m[2, 2], c * le ** 2 / 105)
    assert math.isclose(m[2, 5], -c * le ** 2 / 140)


def test_foundation_matrices_integrals():
    k, ks, le = 1.5e8, 1e7, 0.5
    kw = elements.winkler_stiffness(k, le)
    w_up = np.array([0, 1, 0, 0, 1, 0.0])
    assert math.isclose(w_up @ kw @ w_up, k * le, rel_tol=1e-12)  # uniform settlement
    kss = elements.shear_layer_stiffness(ks, le)
    assert np.max(np.abs(kss @ w_up)) < 1e-9  # no slope, no shear-layer energy
    slope = np.array([0, 0, 1, 0, le, 1.0])  # w = x, theta = 1
    assert math.isclose(slope @ kss @ slope, ks * le, rel_tol=1e-12)


def test_hermite_shapes_reproduce_cubic():
    le = 1.7
    a, b, c, d = 0.3, -1.2, 0.8, 0.25
    w = lambda x: a + b * x + c * x ** 2 + d * x ** 3  # noqa: E731
    dw = lambda x: b + 2 * c * x + 3 * d * x ** 2  # noqa: E731
    dofs = np.array([w(0), dw(0), w(le), dw(le)])
    n, dn, ddn = np.zeros(4), np.zeros(4), np.zeros(4)
    for xi in (0.0, 0.25, 0.6, 1.0):
        for deriv, out in enumerate((n, dn, ddn)):
            kernels.shape(xi, le, 0.0, deriv, out)    # phi = 0: cubic Hermite
        x = xi * le
        assert math.isclose(n @ dofs, w(x), rel_tol=1e-12, abs_tol=1e-12)
        assert math.isclose(dn @ dofs, dw(x), rel_tol=1e-12, abs_tol=1e-12)
        assert math.isclose(ddn @ dofs, 2 * c + 6 * d * x, rel_tol=1e-12, abs_tol=1e-12)


def test_timoshenko_cantilever_exact_with_one_element():
    ei, kga, le, p = 2.0e6, 5.0e6, 2.0, 1.0e3
    k4, _ = elements.timoshenko_matrices(ei, kga, 1.0, 0.0, le)
    # clamp node i, tip load at node j
    tip = np.linalg.solve(k4[2:, 2:], np.array([p, 0.0]))[0]
    assert math.isclose(tip, p * le ** 3 / (3 * ei) + p * le / kga, rel_tol=1e-12)


def test_timoshenko_tends_to_euler_bernoulli():
    ei, le = 3.0e7, 0.8
    k4, m4 = elements.timoshenko_matrices(ei, 1e16, 10.0, 0.0, le)
    keb = elements.beam_stiffness(ei, le)[np.ix_((1, 2, 4, 5), (1, 2, 4, 5))]
    assert np.allclose(k4, keb, rtol=1e-6)
    assert np.allclose(m4, elements.hermite_mass(10.0, le), rtol=1e-6)
