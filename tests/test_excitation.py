"""The crank train's excitation against closed forms derived here.

Every expected value is computed in this file from the textbook kinematics: the piston position
``s = r cos(theta) + sqrt(l^2 - r^2 sin^2(theta))`` (and its velocity) is integrated by adaptive
quadrature (scipy.integrate.quad), never from engsim's transforms; the classical results (an inline four's
second-order force, an inline six's sixth, the cross-plane V8's sqrt(10) m r w^2 p rotating couple, a boxer's
second-order couple, the Lanchester balancer, the gas torque's orders) are then derived from them below.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import quad

from engsim.analysis.excitation import default_orders, excitation, order_loads
from engsim.errors import ModelError, OptionError
from engsim.model.crank_train import BalanceShaft, Counterweight, CrankTrain, Cylinder, GasPressure, PressureCurve
from engsim.model.system import EngineSystem, Mount, RigidBody

#: The engine of the issue's example: stroke 86 mm, rod 152 mm, bore 95.5 mm, 0.95 kg reciprocating.
STROKE, ROD, BORE, M_REC = 0.086, 0.152, 0.0955, 0.95
R = STROKE / 2
LAM = R / ROD
PITCH = 0.09
RPM = 3000.0
W = 2 * math.pi * RPM / 60

#: Agreement with the quadrature: engsim's transforms of the analytic kernels are exact to round-off
#: (8192 samples of a function analytic in theta: the aliasing error is below 1e-16); quad's own error is
#: below its requested 1e-12 (epsabs/epsrel), so 1e-9 of the largest order leaves a wide margin.
RTOL = 1e-9

#: A cancelled order (force or couple): round-off of sums of terms ~ the largest order, 1e-16 each.
ZERO = 1e-12

#: A gas torque from a linearly interpolated pressure table (kinks every 1 degree) sampled at 8192 points
#: over the cycle: the aliasing error of the kinks is ~ (step / period)^2 ~ 1e-6 of the order's coefficient;
#: 1e-4 relative is two decades above it and far below any physical effect.
GAS_RTOL = 1e-4


def _quad(f, k):
    """The complex Fourier coefficient ``(1/pi) int_0^{2 pi} f(theta) e^{-ik theta} d theta`` (f real)."""
    opts = dict(limit=400, epsabs=1e-12, epsrel=1e-12)
    re = quad(lambda t: f(t) * math.cos(k * t), 0, 2 * math.pi, **opts)[0]
    im = quad(lambda t: -f(t) * math.sin(k * t), 0, 2 * math.pi, **opts)[0]
    return (re + 1j * im) / math.pi


def s_over_r(theta, lam=LAM):
    """The textbook piston position per unit crank radius."""
    return math.cos(theta) + math.sqrt(1 / lam ** 2 - math.sin(theta) ** 2)


def v_over_rw(theta, lam=LAM):
    """The textbook piston velocity per unit ``r w``: ``-(sin(theta) + lambda sin(2 theta) / (2 cos(beta)))``."""
    return -(math.sin(theta) + lam * math.sin(2 * theta) / (2 * math.sqrt(1 - lam ** 2 * math.sin(theta) ** 2)))


def acc_coefficient(k, lam=LAM):
    """``A_k``: the coefficient of ``cos(k theta)`` in ``a / (r w^2)``, the exact kinematics.

    ``a = w^2 s''`` and s is periodic, so integrating by parts twice: ``A_k = -k^2 S_k`` with ``S_k`` the
    coefficient of ``cos(k theta)`` in ``s / r`` (which is even in theta: no sine terms).
    """
    return (-k ** 2 * _quad(lambda t: s_over_r(t, lam), k)).real


def torque_coefficient(k, lam=LAM):
    """The order-k complex coefficient of the reciprocating inertia torque per ``m r^2 w^2``, one cylinder.

    ``T = F_p r sin(theta+beta)/cos(beta) = -m a ds/dtheta`` (power balance ``T w = -F_p ds/dt``), so
    ``T / (m r^2 w^2) = -v'(theta) v(theta) = -(1/2) d(v^2)/dtheta`` with ``v = v_over_rw``: its coefficient
    is ``-(1/2) i k C_k(v^2)``.
    """
    return -0.5j * k * _quad(lambda t: v_over_rw(t, lam) ** 2, k)


def system(cg=(0.0, 0.0, 0.0), extra_body=False):
    body = RigidBody(mass=150.0, inertia=np.diag([5.0, 6.0, 7.0]), cg=cg)
    mounts = [Mount(position=(0.2, 0.0, 0.0), rates=(1e5, 1e5, 1e5), name="m1")]
    bodies = ()
    if extra_body:
        bodies = (RigidBody(mass=30.0, inertia=np.diag([1.0, 1.0, 1.0]), name="cradle"),)
        mounts.append(Mount(position=(0.0, 0.0, -0.3), rates=(1e5, 1e5, 1e5), name="m2", between=("ground", "cradle")))
    return EngineSystem(body=body, mounts=tuple(mounts), bodies=bodies)


def crank(cylinders, **kw):
    args = dict(strokes=4, stroke=STROKE, con_rod=ROD, bore=BORE, reciprocating_mass=M_REC,
                crank_centre=(0.0, 0.0, 0.0), cylinders=tuple(cylinders))
    args.update(kw)
    return CrankTrain(**args)


def rot_y(deg):
    """The unit vector at ``deg`` about +Y (the crank axis) from +Z (up): the reference direction e0 = Z."""
    t = math.radians(deg)
    return (math.sin(t), 0.0, math.cos(t))  # R_y(t) Z = (sin t, 0, cos t)


def inline(tdcs, **kw):
    return crank([Cylinder(offset=i * PITCH, axis=(0, 0, 1), tdc_deg=t) for i, t in enumerate(tdcs)], **kw)


def centre_system(n):
    return system(cg=(0.0, (n - 1) * PITCH / 2, 0.0))


def by_order(ex):
    return {o.order: o for o in ex.orders}


def test_quadrature_coefficients_match_the_textbook_series():
    # expanding sqrt(1 - x) = 1 - x/2 - x^2/8 - x^3/16 - 5 x^4/128 (x = lambda^2 sin^2) with the power-reduced
    # sin^2 ... sin^8: A1 = -1, A2 = -(lambda + lambda^3/4 + 15 lambda^5/128 + 35 lambda^7/512),
    # A4 = lambda^3/4 + 3 lambda^5/16 + 35 lambda^7/256, A6 = -(9 lambda^5/128 + 45 lambda^7/512),
    # A8 = 5 lambda^7/256 (the textbook's lambda + lambda^3/4 + 15 lambda^5/128, ... to lambda^5).
    # At lambda = 0.05 the omitted lambda^9 terms are below 2e-13 absolute through A6, and quad's error is
    # smaller: 1e-12 absolute checks the quadrature (A6 ~ 2e-8: relative 5e-5, still a real check)
    lam = 0.05
    series = {1: -1.0, 2: -(lam + lam ** 3 / 4 + 15 * lam ** 5 / 128 + 35 * lam ** 7 / 512),
              4: lam ** 3 / 4 + 3 * lam ** 5 / 16 + 35 * lam ** 7 / 256,
              6: -(9 * lam ** 5 / 128 + 45 * lam ** 7 / 512)}
    for k, expected in series.items():
        assert abs(acc_coefficient(k, lam) - expected) <= 1e-12, k
    assert abs(acc_coefficient(3, lam)) <= 1e-12  # s is even and has only even harmonics beyond the first


def test_single_cylinder_force_is_the_exact_acceleration_series():
    ct = inline([0.0])
    ex = by_order(excitation(system(), ct, RPM, orders=[1, 2, 3, 4, 6]))
    scale = M_REC * R * W ** 2
    for k in (1, 2, 3, 4, 6):
        expected = -scale * acc_coefficient(k)  # the inertia force -m a along +Z, tdc 0: no phase
        assert abs(ex[k].force[2] - expected) <= RTOL * scale, k
        assert np.all(np.abs(ex[k].force[:2]) <= ZERO * scale)


def test_inline_four_flat_crank():
    # firing order 1-3-4-2: cylinders 1..4 at TDC 0, 180, 540, 360 (throws 0, 180, 180, 0)
    ct = inline([0.0, 180.0, 540.0, 360.0])
    ex = excitation(centre_system(4), ct, RPM, orders=[0.5, 1, 2, 4])
    o = by_order(ex)
    scale = M_REC * R * W ** 2
    # first order: sum of e^{-i tdc} = 1 - 1 - 1 + 1 = 0; couple sum of offsets * e^{-i tdc} = 0 - 1 - 2 + 3 = 0
    assert np.all(np.abs(o[1.0].force) <= ZERO * scale)
    assert np.all(np.abs(o[1.0].moment[[0, 2]]) <= ZERO * scale * PITCH)
    # second order: e^{-2i tdc} = 1 for every cylinder: 4 m r w^2 A2, along the cylinder axis
    assert o[2.0].force[2] == pytest.approx(-4 * scale * acc_coefficient(2), rel=RTOL)
    assert abs(o[2.0].force[2]) == pytest.approx(4 * M_REC * R * W ** 2 * abs(acc_coefficient(2)), rel=RTOL)
    assert np.all(np.abs(o[2.0].moment[[0, 2]]) <= ZERO * scale * PITCH)  # symmetric about the centre
    # the torque reaction about the crank axis: the same four cylinders in phase, -4 T_2
    assert o[2.0].moment[1] == pytest.approx(-4 * M_REC * R ** 2 * W ** 2 * torque_coefficient(2), rel=RTOL)
    # no half orders without gas
    assert np.all(np.abs(o[0.5].force) <= ZERO * scale) and np.all(np.abs(o[0.5].moment) <= ZERO * scale)


def test_inline_four_moment_about_an_offset_cg_is_arm_cross_force():
    ct = inline([0.0, 180.0, 540.0, 360.0])
    cg = np.array([0.1, 0.02, 0.3])
    ex = by_order(excitation(system(cg=tuple(cg)), ct, RPM, orders=[2]))
    centre = np.array([0.0, 1.5 * PITCH, 0.0])
    free = by_order(excitation(centre_system(4), ct, RPM, orders=[2]))
    # a force F at the centre plus a free couple: the moment about cg is the couple + (centre - cg) x F
    expected = free[2.0].moment + np.cross(centre - cg, free[2.0].force)
    assert np.allclose(ex[2.0].moment, expected, rtol=0, atol=RTOL * abs(free[2.0].force[2]))


def test_inline_six_1_5_3_6_2_4():
    # 120 degrees between firings in the order 1-5-3-6-2-4: cylinder 1 at 0, 5 at 120, 3 at 240, 6 at 360, ...
    fire = [1, 5, 3, 6, 2, 4]
    tdc = [0.0] * 6
    for j, c in enumerate(fire):
        tdc[c - 1] = 120.0 * j
    ct = inline(tdc)
    orders = [0.5 * j for j in range(1, 13)]
    ex = by_order(excitation(centre_system(6), ct, RPM, orders=orders))
    scale = M_REC * R * W ** 2
    tscale = M_REC * R ** 2 * W ** 2
    for k in orders:
        if k <= 5:  # free forces and rocking couples cancel through order 5
            assert np.all(np.abs(ex[k].force) <= ZERO * scale), k
            assert np.all(np.abs(ex[k].moment[[0, 2]]) <= ZERO * scale * PITCH), k
        # the inertia torque: sum_j e^{-ik 120 j} is 6 at multiples of 3 orders, 0 otherwise
        if k % 3 == 0:
            assert ex[k].moment[1] == pytest.approx(-6 * tscale * torque_coefficient(k), rel=RTOL), k
            assert abs(ex[k].moment[1]) > 1e-3 * tscale
        else:
            assert abs(ex[k].moment[1]) <= ZERO * tscale, k
    assert ex[6.0].force[2] == pytest.approx(-6 * scale * acc_coefficient(6), rel=RTOL)
    assert np.all(np.abs(ex[6.0].moment[[0, 2]]) <= ZERO * scale * PITCH)


def cross_plane_v8(**kw):
    """A 90-degree V8, cross-plane throws 0, 90, 270, 180 (about the crank axis from up), banks at +-45 deg.

    A cylinder on a bank at ``alpha`` is at TDC when its throw (at ``phi + gamma``) points along its axis:
    ``tdc = alpha - gamma`` (mod 360; firing or gas-exchange TDC does not matter to the inertia forces).
    """
    cyl = []
    for j, gamma in enumerate((0.0, 90.0, 270.0, 180.0)):
        for alpha in (45.0, -45.0):  # the two banks share the throw
            cyl.append(Cylinder(offset=j * PITCH, axis=rot_y(alpha), tdc_deg=(alpha - gamma) % 360.0))
    return crank(cyl, **kw)


def test_cross_plane_v8():
    ct = cross_plane_v8()
    ex = by_order(excitation(centre_system(4), ct, RPM, orders=[1, 2]))
    scale = M_REC * R * W ** 2
    # a 90-degree pair's first order is a mass m at crank radius on its throw (u_L cos(psi - 45) +
    # u_R cos(psi + 45) = e0 cos(psi) + e1 sin(psi)), so the throws 0, 90, 270, 180 give no force and
    # a rotating couple m r w^2 p |sum_j j d_j| = m r w^2 p |(-3, -1)| = sqrt(10) m r w^2 p
    assert np.all(np.abs(ex[1.0].force) <= ZERO * scale)
    couple = ex[1.0].moment
    assert abs(couple[1]) <= ZERO * scale * PITCH  # none about the crank axis
    re, im = couple.real, couple.imag
    assert np.linalg.norm(re) == pytest.approx(math.sqrt(10) * scale * PITCH, rel=RTOL)
    assert np.linalg.norm(im) == pytest.approx(math.sqrt(10) * scale * PITCH, rel=RTOL)  # rotating: |Re| = |Im|
    assert abs(re @ im) <= ZERO * (scale * PITCH) ** 2  # ... and perpendicular
    # second order: e^{-2i gamma} = 1, -1, -1, 1 cancels the force, and with offsets 0..3 the couple
    assert np.all(np.abs(ex[2.0].force) <= ZERO * scale)
    assert np.all(np.abs(ex[2.0].moment[[0, 2]]) <= ZERO * scale * PITCH)


def test_cross_plane_v8_counterweights_cancel_the_first_order_couple():
    # counterweights c0 at offset 0 and c3 at 3p with c0 + c3 = 0 and 3 p c3 = -m r p sum_j j d_j:
    # c3 = m r (1, 1/3) in (e0, e1), c0 = -c3, i.e. mass_radius m r sqrt(10)/3 at atan2(1/3, 1), + 180
    mr = M_REC * R * math.sqrt(10) / 3
    angle = math.degrees(math.atan2(1 / 3, 1.0))
    ct = cross_plane_v8(counterweights=(Counterweight(offset=3 * PITCH, mass_radius=mr, angle_deg=angle),
                                        Counterweight(offset=0.0, mass_radius=mr, angle_deg=angle + 180)))
    ex = excitation(centre_system(4), ct, RPM, orders=[1])
    scale = M_REC * R * W ** 2
    total = ex.orders[0]
    assert np.all(np.abs(total.force) <= ZERO * scale)
    assert np.all(np.abs(total.moment) <= ZERO * scale * PITCH)
    # the parts: the reciprocating couple and the counterweights' are equal and opposite
    rec, cw = ex.parts["reciprocating"][0].moment, ex.parts["counterweight"][0].moment
    assert np.linalg.norm(cw) == pytest.approx(math.sqrt(20) * scale * PITCH, rel=RTOL)
    assert np.allclose(rec, -cw, rtol=0, atol=ZERO * scale * PITCH)


def test_boxer_four_second_order_couple_only():
    # opposed cylinders on horizontal axes +-X (90 and 270 degrees from up about Y), throws 0, 180, 180, 0;
    # cylinders alternate sides: axes +X, -X, +X, -X; tdc = alpha - gamma (mod 360)
    cyl = []
    for j, (gamma, alpha) in enumerate(((0, 90), (180, 270), (180, 90), (0, 270))):
        cyl.append(Cylinder(offset=j * PITCH, axis=rot_y(alpha), tdc_deg=(alpha - gamma) % 360.0))
    ct = crank(cyl)
    ex = by_order(excitation(centre_system(4), ct, RPM, orders=[1, 2, 3, 4]))
    scale = M_REC * R * W ** 2
    for k in (1, 2, 3, 4):
        assert np.all(np.abs(ex[k].force) <= ZERO * scale), k
    assert np.all(np.abs(ex[1.0].moment[[0, 2]]) <= ZERO * scale * PITCH)
    # second order: every cylinder's tdc is 90 or 270, so e^{-2i tdc} = -1 for all (at phi = 0 the pistons are
    # at mid-stroke); signs by axis +1, -1, +1, -1 along X; the couple about the centre is
    # sum_j (j - 1.5) p Y x (-c_j F2 X) = p F2 (0 - 1 + 2 - 3) Z, F2 = -m r w^2 A2, Y x X = -Z
    f2 = -scale * acc_coefficient(2)
    expected_z = PITCH * f2 * (0 - 1 + 2 - 3)
    assert ex[2.0].moment[2] == pytest.approx(expected_z, rel=RTOL)
    assert abs(ex[2.0].moment[2]) == pytest.approx(2 * PITCH * scale * abs(acc_coefficient(2)), rel=RTOL)
    assert abs(ex[2.0].moment[0]) <= ZERO * scale * PITCH


def test_lanchester_pair_cancels_the_inline_fours_second_order_force():
    # two shafts at twice crank speed, one each way, about +Y, phase 180 from up, each m r |A2| / 2 * (1/4)...:
    # each gives mr (2w)^2 (cos(psi) Z + sin(psi) (Y x Z)); with psi = +-2 phi + 180 the lateral parts cancel and
    # the vertical sum is -8 mr w^2 cos(2 phi), against the four's +4 m r w^2 |A2| cos(2 phi): mr = m r |A2| / 2
    a2 = abs(acc_coefficient(2))
    mr = M_REC * R * a2 / 2
    centre = 1.5 * PITCH
    shafts = (BalanceShaft(order=2, sense=+1, mass_radius=mr, phase_deg=180.0, position=(0.1, centre, -0.1)),
              BalanceShaft(order=2, sense=-1, mass_radius=mr, phase_deg=180.0, position=(-0.1, centre, -0.1)))
    ct = inline([0.0, 180.0, 540.0, 360.0], balance_shafts=shafts)
    ex = excitation(centre_system(4), ct, RPM, orders=[2])
    scale = M_REC * R * W ** 2
    total = ex.orders[0]
    assert np.all(np.abs(total.force) <= ZERO * scale)
    assert np.all(np.abs(total.moment[[0, 2]]) <= ZERO * scale * PITCH)
    bs = ex.parts["balance_shaft"][0].force
    assert bs[2] == pytest.approx(-4 * M_REC * R * W ** 2 * a2, rel=RTOL)
    # each shaft alone: a rotating force of constant magnitude mr (2w)^2 (|Re| = |Im|)
    one = excitation(centre_system(4), inline([0.0], balance_shafts=shafts[:1]), RPM, orders=[2])
    f = one.parts["balance_shaft"][0].force
    assert np.linalg.norm(f.real) == pytest.approx(mr * 4 * W ** 2, rel=RTOL)
    assert np.linalg.norm(f.imag) == pytest.approx(mr * 4 * W ** 2, rel=RTOL)


def pressure_table():
    """An illustrative firing curve in 1-degree steps: a compression/expansion bump around firing TDC."""
    x = np.arange(0.0, 721.0)
    peak = 60e5 * np.exp(-0.5 * ((np.where(x > 360, x - 720, x) - 12.0) / 25.0) ** 2)
    return PressureCurve(crank_angle_deg=x, pressure=peak + 0.2e5)


def gas_torque_coefficient(k, curve, tdc=0.0):
    """One cylinder's order-k gas torque reaction ``-T``, by quadrature of ``p A r sin(theta+beta)/cos(beta)``
    over the 720-degree cycle, the table interpolated linearly (its kinks as quad's breakpoints)."""
    x, p = np.array(curve.crank_angle_deg), np.array(curve.pressure)
    area = math.pi * BORE ** 2 / 4

    def torque(theta):
        beta = math.asin(LAM * math.sin(theta))
        return np.interp(math.degrees(theta), x, p) * area * R * math.sin(theta + beta) / math.cos(beta)

    opts = dict(limit=2000, epsabs=1e-9, epsrel=1e-12)
    cyc = 4 * math.pi
    pts = np.radians(x[1:-1])
    re = sum(quad(lambda t: torque(t) * math.cos(k * t), a, b, **opts)[0] for a, b in zip(np.r_[0, pts], np.r_[pts, cyc]))
    im = sum(quad(lambda t: -torque(t) * math.sin(k * t), a, b, **opts)[0] for a, b in zip(np.r_[0, pts], np.r_[pts, cyc]))
    return -(2 / cyc) * (re + 1j * im) * np.exp(-1j * k * math.radians(tdc))


def test_single_cylinder_gas_torque_is_the_quadrature_of_the_table():
    curve = pressure_table()
    ct = inline([100.0], reciprocating_mass=0.0, gas=GasPressure(curves=(curve,)))
    ex = by_order(excitation(system(), ct, RPM, orders=[0.5, 1, 3]))
    for k in (0.5, 1, 3):
        expected = gas_torque_coefficient(k, curve, tdc=100.0)
        assert abs(ex[k].moment[1] - expected) <= GAS_RTOL * abs(expected), k


@pytest.mark.parametrize("n", [3, 4, 6])
def test_even_firing_gas_torque_only_at_multiples_of_half_n(n):
    curve = pressure_table()
    tdc = [720.0 * j / n for j in range(n)]
    ct = inline(tdc, reciprocating_mass=0.0, gas=GasPressure(curves=(curve,)))
    orders = [0.5 * j for j in range(1, 4 * n + 1)]
    ex = excitation(centre_system(n), ct, RPM, orders=orders)
    one = by_order(excitation(system(), inline([0.0], reciprocating_mass=0.0, gas=GasPressure(curves=(curve,))),
                              RPM, orders=orders))
    largest = max(abs(o.moment[1]) for o in one.values())
    for o in ex.orders:
        multiple = (o.order / (n / 2)) % 1 == 0
        torque = o.moment[1]
        if multiple:  # sum_j e^{-ik 720 j / n} = n: n times one cylinder's, which is not small there
            assert abs(torque - n * one[o.order].moment[1]) <= RTOL * n * largest
            if o.order == n / 2:  # the firing order itself carries a large share of one cylinder's torque
                assert abs(torque) > 0.1 * n * largest
        else:
            assert abs(torque) <= ZERO * n * largest, o.order
        assert np.all(np.abs(o.force) == 0.0)  # gas gives no free force
    assert all(np.all(np.abs(o.force) == 0.0) for o in ex.parts["gas"])


def test_gas_curves_by_rpm_interpolate_linearly():
    base = pressure_table()
    twice = PressureCurve(crank_angle_deg=base.crank_angle_deg, pressure=2 * np.array(base.pressure))
    gas = GasPressure(curves=(base, twice), rpm=(1000.0, 3000.0))
    ct = inline([0.0], reciprocating_mass=0.0, gas=gas)
    one = excitation(system(), inline([0.0], reciprocating_mass=0.0, gas=GasPressure(curves=(base,))), 2000,
                     orders=[1]).orders[0].moment[1]
    mid = excitation(system(), ct, 2000, orders=[1]).orders[0].moment[1]
    low = excitation(system(), ct, 500, orders=[1]).orders[0].moment[1]
    high = excitation(system(), ct, 9000, orders=[1]).orders[0].moment[1]
    assert mid == pytest.approx(1.5 * one, rel=RTOL)  # linear in p: halfway between 1x and 2x
    assert low == pytest.approx(one, rel=RTOL)  # constant beyond the ends
    assert high == pytest.approx(2 * one, rel=RTOL)


def test_rotating_mass_is_a_centrifugal_force_along_the_throw():
    # one throw with 1.2 kg at crank radius, tdc 30: its force m r w^2 along the throw, which points up at phi=30
    ct = crank([Cylinder(offset=0.0, axis=(0, 0, 1), tdc_deg=30.0, rotating_mass=1.2)], reciprocating_mass=0.0)
    f = excitation(system(), ct, RPM, orders=[1]).parts["rotating"][0].force
    phi = np.radians(np.arange(0, 360, 15))
    history = np.real(np.outer(np.exp(1j * phi), f))
    throw = np.array([rot_y(math.degrees(p) - 30.0) for p in phi])  # R_y(phi - tdc) Z
    assert np.allclose(history, 1.2 * R * W ** 2 * throw, rtol=0, atol=RTOL * 1.2 * R * W ** 2)


def test_counterweight_and_balance_shaft_directions_over_a_turn():
    # a counterweight at angle 120 points along R_y(phi + 120) Z; a shaft about +Y with sense -1, order 2 and
    # phase 30 along cos(psi) Z + sin(psi) (Y x Z = X), psi = -2 phi + 30 degrees
    cw = Counterweight(offset=0.0, mass_radius=0.02, angle_deg=120.0)
    shaft = BalanceShaft(order=2, sense=-1, mass_radius=0.004, phase_deg=30.0, position=(0.0, 0.0, -0.1))
    ct = inline([0.0], reciprocating_mass=0.0, counterweights=(cw,), balance_shafts=(shaft,))
    ex = excitation(system(), ct, RPM, orders=[1, 2])
    phi = np.radians(np.arange(0, 360, 10))
    f_cw = ex.parts["counterweight"][0].force
    expected = np.array([rot_y(math.degrees(p) + 120.0) for p in phi]) * 0.02 * W ** 2
    assert np.allclose(np.real(np.outer(np.exp(1j * phi), f_cw)), expected, rtol=0, atol=RTOL * 0.02 * W ** 2)
    f_bs = ex.parts["balance_shaft"][1].force
    psi = -2 * phi + math.radians(30.0)
    expected = 0.004 * (2 * W) ** 2 * np.stack([np.sin(psi), 0 * psi, np.cos(psi)], axis=1)
    got = np.real(np.outer(np.exp(2j * phi), f_bs))
    assert np.allclose(got, expected, rtol=0, atol=RTOL * 0.004 * (2 * W) ** 2)
    # the shaft's force at its point: the moment about the C.G. (origin) is position x force
    m_bs = ex.parts["balance_shaft"][1].moment
    assert np.allclose(m_bs, np.cross([0.0, 0.0, -0.1], f_bs), rtol=0, atol=RTOL * abs(f_bs).max())


def rotation(seed=3):
    q, _ = np.linalg.qr(np.random.default_rng(seed).normal(size=(3, 3)))
    return q * np.sign(np.linalg.det(q))


def test_free_force_magnitude_is_invariant_under_a_rotation_of_the_layout():
    q = rotation()
    shafts = (BalanceShaft(order=2, sense=1, mass_radius=0.004, phase_deg=30.0, position=(0.1, 0.1, -0.1)),)
    cws = (Counterweight(offset=0.1, mass_radius=0.02, angle_deg=200.0),)
    base = cross_plane_v8(counterweights=cws, balance_shafts=shafts, crank_centre=(0.05, -0.1, 0.2))
    turned = CrankTrain(
        strokes=4, stroke=STROKE, con_rod=ROD, bore=BORE, reciprocating_mass=M_REC,
        crank_centre=tuple(q @ base.crank_centre_array), crank_axis=tuple(q @ base.crank_axis_array),
        up=tuple(q @ np.array(base.up)),
        cylinders=tuple(Cylinder(offset=c.offset, axis=tuple(q @ c.axis_array), tdc_deg=c.tdc_deg)
                        for c in base.cylinders),
        counterweights=cws,
        balance_shafts=tuple(BalanceShaft(order=s.order, sense=s.sense, mass_radius=s.mass_radius,
                                          phase_deg=s.phase_deg, position=tuple(q @ np.array(s.position)),
                                          direction=tuple(q @ np.array(s.direction))) for s in base.balance_shafts))
    cg = np.array([0.02, 0.1, 0.05])
    a = excitation(system(cg=tuple(cg)), base, RPM, orders=[1, 2, 4])
    b = excitation(system(cg=tuple(q @ cg)), turned, RPM, orders=[1, 2, 4])
    for x, y in zip(a.orders, b.orders):
        scale = max(np.linalg.norm(x.force), 1.0)
        assert np.linalg.norm(y.force) == pytest.approx(np.linalg.norm(x.force), rel=RTOL, abs=ZERO * scale)
        assert np.allclose(y.force, q @ x.force, rtol=0, atol=RTOL * scale)  # and it turns with the layout
        assert np.allclose(y.moment, q @ x.moment, rtol=0, atol=RTOL * np.linalg.norm(x.moment))


def test_inertia_parts_scale_with_w_squared_and_gas_does_not():
    ct = inline([0.0, 180.0, 540.0, 360.0], gas=GasPressure(curves=(pressure_table(),)),
                counterweights=(Counterweight(offset=0.1, mass_radius=0.01, angle_deg=90.0),))
    a = excitation(system(), ct, 1500, orders=[1, 2])
    b = excitation(system(), ct, 3000, orders=[1, 2])
    for part in ("reciprocating", "rotating", "counterweight", "balance_shaft"):
        for x, y in zip(a.parts[part], b.parts[part]):
            assert np.allclose(y.load, 4 * x.load, rtol=1e-13, atol=1e-300)
    for x, y in zip(a.parts["gas"], b.parts["gas"]):
        assert np.array_equal(x.load, y.load)
    for i in range(2):  # the parts sum to the total
        total = sum(a.parts[p][i].load for p in a.parts)
        assert np.allclose(a.orders[i].load, total, rtol=1e-14, atol=0)


def test_order_loads_is_excitation_at_every_rpm_in_the_crank_trains_body():
    ct = inline([0.0, 180.0, 540.0, 360.0], gas=GasPressure(curves=(pressure_table(),)), body="cradle")
    s = system(extra_body=True)
    rpms = np.linspace(600, 6000, 7)
    orders = [0.5, 1, 2, 4]
    loads = order_loads(s, ct, rpms, orders)
    assert loads.shape == (7, 4, 12)
    assert np.all(loads[:, :, :6] == 0)
    for i, rpm in enumerate(rpms):
        ex = excitation(s, ct, rpm, orders)
        expected = np.array([o.load for o in ex.orders])
        assert np.allclose(loads[i, :, 6:], expected, rtol=1e-13, atol=1e-12 * np.abs(expected).max())


def test_default_orders_and_bad_requests():
    assert default_orders(inline([0, 180, 540, 360])) == (0.5, 1.0, 1.5, 2.0, 2.5, 3.0, 3.5, 4.0)
    assert default_orders(inline([0] * 6)) == tuple(0.5 * j for j in range(1, 13))
    two = crank([Cylinder(offset=0, axis=(0, 0, 1), tdc_deg=0)], strokes=2)
    assert default_orders(two) == (1.0, 2.0, 3.0, 4.0)
    with pytest.raises(OptionError, match="multiple of 1"):
        excitation(system(), two, RPM, orders=[0.5])
    with pytest.raises(OptionError, match="rpm"):
        excitation(system(), two, -5.0)
    with pytest.raises(ModelError, match="not a body"):
        excitation(system(), inline([0.0], body="gearbox"), RPM)


# ---------------------------------------------------------------------------------------------- the command
def test_command_json_keys_and_the_examples_balancer(capsys):
    import json

    from engsim.cli import main
    assert main(["excitation", "--example", "i4-lanchester", "--rpm", "3000", "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert set(doc) == {"rpm", "body", "cg", "units", "orders", "parts"}
    assert doc["rpm"] == 3000.0 and doc["body"] == "engine" and doc["cg"] == [0.02, 0.26, 0.36]
    assert set(doc["parts"]) == {"gas", "reciprocating", "rotating", "counterweight", "balance_shaft"}
    assert [o["order"] for o in doc["orders"]] == [0.5 * j for j in range(1, 9)]
    for o in doc["orders"] + [o for part in doc["parts"].values() for o in part]:
        assert set(o) == {"order", "force", "moment"}
        for key in ("force", "moment"):
            assert set(o[key]) == {"magnitude", "phase_deg"} and len(o[key]["magnitude"]) == 3
    # the example's numbers (its file): m_rec 0.55 kg, r 0.043 m, l 0.1435 m, two shafts of 0.00363 kg*m at
    # phase 180: the vertical second-order force is 4 m r w^2 |A2| - 2 * 0.00363 * (2 w)^2
    w = 2 * math.pi * 3000 / 60
    a2 = abs(acc_coefficient(2, 0.043 / 0.1435))
    second = doc["orders"][3]
    rec = 4 * 0.55 * 0.043 * w ** 2 * a2
    assert second["force"]["magnitude"][2] == pytest.approx(abs(rec - 2 * 0.00363 * 4 * w ** 2), abs=RTOL * rec)
    assert doc["parts"]["reciprocating"][3]["force"]["magnitude"][2] == pytest.approx(rec, rel=RTOL)
    assert doc["parts"]["reciprocating"][3]["force"]["phase_deg"][2] == pytest.approx(0.0, abs=1e-9)  # up at phi=0
    assert main(["excitation", "--example", "i4-lanchester", "--rpm", "800"]) == 0
    assert "Part: balance_shaft" in capsys.readouterr().out


@pytest.mark.parametrize("argv, flag", [
    (["--example", "i4-lanchester", "--rpm", "3000", "--orders", "0.3"], "--orders"),
    (["--example", "i4-lanchester", "--rpm", "-10"], "--rpm"),
    (["--example", "i4-lanchester", "--rpm", "fast"], "--rpm"),
    (["--example", "v6-diesel", "--rpm", "800"], "crank_train"),
])
def test_command_bad_requests_exit_2_with_one_line(capsys, argv, flag):
    from engsim.cli import main
    assert main(["excitation"] + argv) == 2
    out = capsys.readouterr()
    assert out.out == "" and out.err.strip().count("\n") == 0 and flag in out.err
