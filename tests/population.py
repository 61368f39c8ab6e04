"""Generated correct models for the verifier's own population test (tests/test_verify_population.py) and
benchmark (benchmarks/bench_verify_population.py).

Each generator takes a numpy Generator and returns a physically valid EngineSystem (positive definite
inertias with A + B >= C, positive rates, no free direction) of one kind the verifier must pass:

- ``symmetric``: one body on four identical mounts on a square, Ixx = Iyy: exactly repeated pairs;
- ``cradle``: an engine (120-300 kg) on 3-4 inclined mounts on a cradle (25-60 kg) on 4-6 inclined ground mounts;
- ``chain3``: an engine on a cradle on a subframe on ground (18 DOF);
- ``wide_band``: an engine on soft shear mounts on a stiff cradle: modes from 0.6-0.8 Hz to 300-450 Hz;
- ``low_first``: a two-body system with its first mode near 2 Hz;
- ``any_up``: one body with ``up`` along a random axis (gravity along -up) and per-mount static ratios;
- ``curves_case``: one body on mounts with progressive static curves and a load case that takes them past
  their first kink (verified at that operating point: :data:`KIND_OPTIONS`);
- ``hydraulic``: one body on four mounts, two of them hydromounts in compression (verified with the
  forced-response check, the sine dwell of the lumped models).

Nothing here is computed by engsim: the systems are data, and the verifier is judged on them.
"""

from __future__ import annotations

import numpy as np

from engsim.model.orientation import mount_rotation
from engsim.model.system import EngineSystem, HydraulicMount, LoadCase, Mount, MountCurve, RigidBody


def _inertia(rng, mass, size):
    """A random valid inertia tensor (kg*m^2) of a box-like body of ``mass`` and half-sizes ~``size``."""
    half = np.asarray(size, float) * rng.uniform(0.7, 1.3, 3)
    moments = mass / 3.0 * np.array([half[1] ** 2 + half[2] ** 2, half[0] ** 2 + half[2] ** 2,
                                     half[0] ** 2 + half[1] ** 2])  # a box: A + B >= C holds
    r = mount_rotation(rng.uniform(-40, 40, 3))
    return r @ np.diag(moments) @ r.T


def _mounts(rng, n, centre, spread, z, rates, between, prefix, incline=35.0, viscous=True):
    angles = np.linspace(0, 2 * np.pi, n, endpoint=False) + rng.uniform(0, 0.5)
    out = []
    for i, a in enumerate(angles):
        pos = np.asarray(centre, float) + [spread[0] * np.cos(a), spread[1] * np.sin(a), z]
        k = np.asarray(rates, float) * rng.uniform(0.7, 1.3, 3)
        # angles (0, -90, 0) put the compression axis along +Z (vertical); inclined by up to ``incline`` degrees
        tilt = rng.uniform(-incline, incline, 3) + [0.0, -90.0, 0.0]
        out.append(Mount(position=tuple(pos), rates=tuple(k), angles_deg=tuple(tilt),
                         viscous=tuple(k * rng.uniform(2e-4, 6e-4, 3)) if viscous else (0.0, 0.0, 0.0),
                         name=f"{prefix}{i + 1}", between=between))
    return out


def symmetric(rng) -> EngineSystem:
    mass = rng.uniform(50, 250)
    ixy = rng.uniform(0.5, 3.0)
    inertia = np.diag([ixy, ixy, rng.uniform(0.6, 1.9) * ixy])
    a = rng.uniform(0.15, 0.35)
    k = (rng.uniform(5e4, 3e5), rng.uniform(1e4, 8e4))
    mounts = tuple(Mount(position=(sx * a, sy * a, 0.0), rates=(k[0], k[1], k[1]), name=f"m{i + 1}",
                         viscous=(50.0, 20.0, 20.0), angles_deg=(0.0, -90.0, 0.0))
                   for i, (sx, sy) in enumerate([(1, 1), (-1, 1), (1, -1), (-1, -1)]))
    return EngineSystem(body=RigidBody(mass=mass, inertia=inertia), mounts=mounts, static_ratio=1.0,
                        title="symmetric block")


def cradle(rng, cg_height=0.45) -> EngineSystem:
    me, mc = rng.uniform(120, 300), rng.uniform(25, 60)
    engine = RigidBody(mass=me, inertia=_inertia(rng, me, (0.3, 0.25, 0.25)), cg=(0.0, 0.0, cg_height))
    crad = RigidBody(mass=mc, inertia=_inertia(rng, mc, (0.45, 0.35, 0.06)), cg=(0.0, 0.0, 0.15), name="cradle")
    top = _mounts(rng, int(rng.integers(3, 5)), (0, 0, 0), (0.3, 0.25), 0.3, (2e5, 8e4, 8e4), ("cradle", "engine"), "e")
    low = _mounts(rng, int(rng.integers(4, 7)), (0, 0, 0), (0.5, 0.4), 0.1, (6e5, 3e5, 3e5), ("ground", "cradle"), "c")
    return EngineSystem(body=engine, bodies=(crad,), mounts=tuple(top + low), title="engine on cradle")


def chain3(rng) -> EngineSystem:
    me, mc, ms = rng.uniform(120, 250), rng.uniform(25, 50), rng.uniform(40, 80)
    engine = RigidBody(mass=me, inertia=_inertia(rng, me, (0.3, 0.25, 0.25)), cg=(0.0, 0.0, 0.6))
    crad = RigidBody(mass=mc, inertia=_inertia(rng, mc, (0.4, 0.3, 0.06)), cg=(0.0, 0.0, 0.3), name="cradle")
    sub = RigidBody(mass=ms, inertia=_inertia(rng, ms, (0.6, 0.5, 0.08)), cg=(0.0, 0.0, 0.1), name="subframe")
    m = (_mounts(rng, 4, (0, 0, 0), (0.3, 0.25), 0.45, (2e5, 8e4, 8e4), ("cradle", "engine"), "e")
         + _mounts(rng, 4, (0, 0, 0), (0.45, 0.35), 0.2, (5e5, 2e5, 2e5), ("subframe", "cradle"), "c")
         + _mounts(rng, 4, (0, 0, 0), (0.6, 0.5), 0.0, (1e6, 5e5, 5e5), ("ground", "subframe"), "s"))
    return EngineSystem(body=engine, bodies=(crad, sub), mounts=tuple(m), title="three-body chain")


def wide_band(rng) -> EngineSystem:
    """Soft shear mounts under a heavy engine (first mode 0.6 to 0.8 Hz) on a light, very stiffly mounted cradle (its
    modes up to 300-450 Hz); the engine's C.G. near its mounts' height, or the weight would tip it over on so
    soft a shear (a negative static tangent)."""
    me, mc = rng.uniform(150, 250), rng.uniform(25, 35)
    engine = RigidBody(mass=me, inertia=_inertia(rng, me, (0.3, 0.25, 0.25)), cg=(0.0, 0.0, 0.32))
    crad = RigidBody(mass=mc, inertia=_inertia(rng, mc, (0.4, 0.3, 0.05)), cg=(0.0, 0.0, 0.15), name="cradle")
    top = _mounts(rng, 4, (0, 0, 0), (0.3, 0.25), 0.3, (1.5e5, 1.0e3, 1.0e3), ("cradle", "engine"), "e",
                  incline=3.0)
    low = _mounts(rng, 4, (0, 0, 0), (0.4, 0.3), 0.1, (2.0e7, 1.0e7, 1.0e7), ("ground", "cradle"), "c",
                  incline=5.0)
    return EngineSystem(body=engine, bodies=(crad,), mounts=tuple(top + low), static_ratio=1.0,
                        title="0.7 to 300 Hz")


def low_first(rng) -> EngineSystem:
    """The engine on its cradle with soft shear (lateral, fore/aft) engine mounts: a first mode near 2 Hz and a
    sag of a few mm (the compression rates keep their size); the C.G. near the mounts' height, or the weight
    on so soft a shear would tip it over (a negative static tangent)."""
    s = cradle(rng, cg_height=0.33)
    soft = tuple(Mount(position=m.position, rates=(m.rates[0], m.rates[1] * 0.03, m.rates[2] * 0.03),
                       angles_deg=(0.0, -90.0, 0.0), viscous=m.viscous, name=m.name,
                       between=m.between) if m.between[0] == "cradle" else m
                 for m in s.mounts)
    return EngineSystem(body=s.body, bodies=s.bodies, mounts=soft, title="low first mode")


def any_up(rng) -> EngineSystem:
    """One body whose ``up`` is a random signed coordinate axis (gravity along -up): four mounts around the C.G.
    in the plane across ``up``, compression along ``up``, each with its own static ratio."""
    axis = int(rng.integers(0, 3))
    up = np.zeros(3)
    up[axis] = float(rng.choice([-1.0, 1.0]))
    a, b = np.eye(3)[(axis + 1) % 3], np.eye(3)[(axis + 2) % 3]  # the plane across up
    mass = rng.uniform(100, 250)
    mounts = []
    for i, phi in enumerate(np.linspace(0, 2 * np.pi, 4, endpoint=False) + rng.uniform(0, 0.5)):
        pos = 0.3 * np.cos(phi) * a + 0.25 * np.sin(phi) * b - 0.2 * up
        lateral = np.cross(up, a) if i % 2 else a  # any unit vector across up
        k = np.array([2e5, 8e4, 8e4]) * rng.uniform(0.7, 1.3, 3)
        mounts.append(Mount(position=tuple(pos), rates=tuple(k), axes=(tuple(up), tuple(lateral),
                                                                        tuple(np.cross(up, lateral))),
                            viscous=tuple(k * 4e-4), name=f"m{i + 1}", static_ratio=float(rng.uniform(1.0, 2.0))))
    return EngineSystem(body=RigidBody(mass=mass, inertia=_inertia(rng, mass, (0.3, 0.25, 0.25))),
                        mounts=tuple(mounts), up=tuple(up), title=f"up {up.tolist()}")


def _vertical_four(rng, mass, rates, **extra):
    """Four mounts around the C.G. 0.2 m below it, compression vertical (angles (0, -90, 0))."""
    out = []
    for i, phi in enumerate(np.linspace(0, 2 * np.pi, 4, endpoint=False) + rng.uniform(0, 0.5)):
        k = np.asarray(rates, float) * rng.uniform(0.8, 1.2, 3)
        out.append(dict(position=(0.3 * np.cos(phi), 0.25 * np.sin(phi), -0.2), rates=tuple(k),
                        angles_deg=(0.0, -90.0, 0.0), viscous=tuple(k * 4e-4), name=f"m{i + 1}", **extra))
    return out


def curves_case(rng) -> EngineSystem:
    """Progressive curves on every axis (slope rate/1.4 to 8 mm, 2.5 times that to 11 mm, 10 times beyond,
    symmetric) and a drive couple about Y that takes the mounts past 8 mm."""
    mass = rng.uniform(150, 250)
    mounts = []
    for m in _vertical_four(rng, mass, (2e5, 8e4, 8e4)):
        curves = []
        for k in m["rates"]:
            k0 = k / 1.4
            d = np.array([-0.013, -0.011, -0.008, 0.0, 0.008, 0.011, 0.013])
            f8, f11 = k0 * 0.008, k0 * 0.008 + 2.5 * k0 * 0.003
            f13 = f11 + 10 * k0 * 0.002
            curves.append(MountCurve(deflection=tuple(d), force=(-f13, -f11, -f8, 0.0, f8, f11, f13)))
        mounts.append(Mount(**m, curves=tuple(curves)))
    torque = float(rng.uniform(1500, 2500)) * float(rng.choice([-1.0, 1.0]))
    return EngineSystem(body=RigidBody(mass=mass, inertia=_inertia(rng, mass, (0.3, 0.25, 0.25))),
                        mounts=tuple(mounts), load_cases=(LoadCase(name="drive", torque=(0.0, torque, 0.0)),),
                        title="curves at an operating point")


def hydraulic(rng) -> EngineSystem:
    mass = rng.uniform(150, 250)
    mounts = []
    for i, m in enumerate(_vertical_four(rng, mass, (2e5, 8e4, 8e4))):
        if i < 2:  # a hydromount in compression: main rubber at the axis's rate, fluid mass tuned near 10 Hz
            k_r = m["rates"][0]
            m_f = float(rng.uniform(30, 80))
            hm = HydraulicMount(k_r=k_r, c_r=100.0, m_f=m_f, c_f=float(rng.uniform(2000, 4000)),
                                k_f=float(m_f * (2 * np.pi * rng.uniform(8, 14)) ** 2))
            m = dict(m, viscous=(0.0,) + m["viscous"][1:], dynamic=(hm, None, None))
        mounts.append(Mount(**m))
    return EngineSystem(body=RigidBody(mass=mass, inertia=_inertia(rng, mass, (0.3, 0.25, 0.25))),
                        mounts=tuple(mounts), title="hydraulic mounts")


KINDS = {"symmetric": symmetric, "cradle": cradle, "chain3": chain3, "wide_band": wide_band,
         "low_first": low_first, "any_up": any_up, "curves_case": curves_case, "hydraulic": hydraulic}

#: The verify options each kind is checked with (the operating point of a load case; the sine dwell).
KIND_OPTIONS = {"curves_case": {"case": "drive"}, "hydraulic": {"frf": True}}


def population(n: int, seed: int = 0) -> list:
    """``n`` (kind, seed, system) triples, the kinds in turn."""
    names = list(KINDS)
    out = []
    for i in range(n):
        kind = names[i % len(names)]
        rng = np.random.default_rng([seed, i])
        out.append((kind, i, KINDS[kind](rng)))
    return out
