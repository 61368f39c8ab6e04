"""The batched array representation of a model: N variants of one layout as arrays.

:class:`Layout` is what a batch of systems shares (body and mount names, who joins whom);
:class:`SystemArrays` holds N variants of that layout as arrays with a leading batch axis (SI; angles in
degrees), and turns a case back into an :class:`~engsim.model.system.EngineSystem`.  Pure model: no
assembly and no eigen-solving (that is :mod:`engsim.analysis.kernel`, which re-exports both names), so the
parameter layer (:mod:`engsim.parameters`) can build arrays without depending on the analysis.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import numpy as np

from engsim.errors import ModelError
from engsim.model.system import DEFAULT_STATIC_RATIO, EngineSystem, RigidBody, dof_names

__all__ = ["Layout", "SystemArrays", "check_ratio", "ROTATIONAL", "ROTATIONAL_OF"]

#: SystemArrays' rotational fields (Mount.rotational_rates, ...), and the one beside each translational field
ROTATIONAL = ("rotational_rates", "rotational_viscous", "rotational_structural")
ROTATIONAL_OF = {"rates": "rotational_rates", "viscous": "rotational_viscous", "structural": "rotational_structural"}


@dataclass(frozen=True)
class Layout:
    """What a batch of systems shares: body and mount names and who joins whom.

    ``base[j]`` and ``carried[j]`` are body indices of mount j (-1: ground).  ``free``: the free DOF's
    positions in the 6n coordinate layout (:attr:`EngineSystem.free_index`), None when every body has six
    (the matrices the kernel solves are then 6n x 6n; else nf x nf, the held rows and columns deleted).
    """

    body_names: tuple
    mount_names: tuple
    base: tuple
    carried: tuple
    free: tuple | None = None

    @property
    def n_bodies(self) -> int:
        return len(self.body_names)

    @property
    def n_mounts(self) -> int:
        return len(self.mount_names)

    @property
    def n_dof(self) -> int:
        """The number of free DOF (6n when no body is reduced)."""
        return 6 * len(self.body_names) if self.free is None else len(self.free)

    @property
    def n_coordinates(self) -> int:
        return 6 * len(self.body_names)

    @property
    def is_reduced(self) -> bool:
        return self.free is not None

    @property
    def dof_names(self) -> tuple:
        names = dof_names(self.body_names)
        return names if self.free is None else tuple(names[i] for i in self.free)

    @classmethod
    def of(cls, system: EngineSystem) -> "Layout":
        top = system.topology
        return cls(body_names=system.body_names, mount_names=tuple(m.name for m in system.mounts),
                   base=tuple(b for b, _ in top), carried=tuple(c for _, c in top),
                   free=tuple(int(i) for i in system.free_index) if system.is_reduced else None)


@dataclass
class SystemArrays:
    """N variants of one layout as arrays (SI; angles in degrees).

    mass (N, n), inertia (N, n, 3, 3), cg (N, n, 3), positions (N, m, 3)
    global, rates, angles, viscous, structural (N, m, 3); rotational_rates, rotational_viscous,
    rotational_structural (N, m, 3) about each mount's P, Q, R (N*m/rad, N*m*s/rad; None: zeros); ``labels`` (N,)
    text per case.  ``base`` supplies what arrays do not hold (names,
    principal angles, title, legacy cradle data) when a case becomes an
    :class:`EngineSystem` again.
    """

    layout: Layout
    mass: np.ndarray
    inertia: np.ndarray
    cg: np.ndarray
    positions: np.ndarray
    rates: np.ndarray
    angles: np.ndarray
    viscous: np.ndarray
    structural: np.ndarray
    gravity: float = 9.8
    labels: list = field(default_factory=list)
    up: tuple = (0.0, 0.0, 1.0)  # unit; gravity acts along -up (shared by the batch, like gravity)
    #: (6n, 6n) or None: a stiffness added to every case's assembled K, shared by the batch and held fixed
    #: as the cases' values change (the operating point's preload, EngineSystem.preload_stiffness)
    preload: np.ndarray | None = None
    #: the file's dynamic/static ratio (EngineSystem.static_ratio; None: a command's --ratio, else 1.4) and
    #: (m,) each mount's own (NaN: none; None: no mount has one), shared by the batch: static_ratios() resolves
    #: them with the precedence of EngineSystem.static_ratios (issue 17)
    static_ratio: float | None = None
    mount_ratios: np.ndarray | None = None
    #: (N, m, 3) each mount's rotational rates and dampings about P, Q, R (Mount.rotational_*); None: zeros
    rotational_rates: np.ndarray | None = None
    rotational_viscous: np.ndarray | None = None
    rotational_structural: np.ndarray | None = None

    def __post_init__(self):
        for f in ROTATIONAL:
            if getattr(self, f) is None:
                setattr(self, f, np.zeros_like(np.asarray(self.rates, float)))

    def __len__(self):
        return self.mass.shape[0]

    _FIELDS = ("mass", "inertia", "cg", "positions", "rates", "angles", "viscous", "structural") + ROTATIONAL

    def has_rotational(self, what: str = "rates") -> bool:
        """True when a case has a non-zero rotational value of ``what`` (``"rates"``, ``"viscous"``,
        ``"structural"``)."""
        return bool(np.any(getattr(self, ROTATIONAL_OF[what]) != 0))

    @classmethod
    def from_system(cls, system: EngineSystem, n: int = 1) -> "SystemArrays":
        """``n`` copies of ``system``."""
        bodies, mounts = system.all_bodies, system.mounts

        def rep(a):
            return np.repeat(np.asarray(a, float)[None], n, axis=0)

        return cls(layout=Layout.of(system), mass=rep([b.mass for b in bodies]),
                   inertia=rep([b.inertia for b in bodies]), cg=rep([b.cg for b in bodies]),
                   positions=rep([m.position for m in mounts]), rates=rep([m.rates for m in mounts]),
                   angles=rep([m.angles_deg for m in mounts]), viscous=rep([m.viscous for m in mounts]),
                   structural=rep([m.structural for m in mounts]), gravity=system.gravity, labels=["base"] * n,
                   up=tuple(system.up), preload=system.preload_stiffness_array, **_ratio_fields(system),
                   **{f: rep([getattr(m, f) for m in mounts]).reshape(n, len(mounts), 3) for f in ROTATIONAL})

    @classmethod
    def stack(cls, systems) -> "SystemArrays":
        """Systems of one layout (same bodies, mounts and topology) as one batch."""
        systems = list(systems)
        parts = [cls.from_system(s) for s in systems]
        lay = parts[0].layout
        for i, p in enumerate(parts):
            if p.layout != lay:
                raise ModelError(f"system {i} has another layout (bodies, mounts or between) than system 0",
                                 field="systems", hint="batch systems of one layout together")
        out = cls(layout=lay, gravity=systems[0].gravity, labels=[s.title for s in systems], up=systems[0].up,
                  preload=parts[0].preload, static_ratio=parts[0].static_ratio, mount_ratios=parts[0].mount_ratios,
                  **{f: np.concatenate([getattr(p, f) for p in parts]) for f in cls._FIELDS})
        if any((s.static_ratio, tuple(m.static_ratio for m in s.mounts))
               != (systems[0].static_ratio, tuple(m.static_ratio for m in systems[0].mounts)) for s in systems):
            raise ModelError("systems of one batch must share the static ratios (the file's and each mount's)",
                             field="static_ratio")
        if any(s.preload_stiffness != systems[0].preload_stiffness for s in systems):
            raise ModelError("systems of one batch must share the preload stiffness", field="preload_stiffness")
        if any(s.gravity != systems[0].gravity for s in systems):
            raise ModelError("systems of one batch must share the gravity", field="gravity")
        if any(s.up != systems[0].up for s in systems):
            raise ModelError("systems of one batch must share the up direction", field="up")
        return out

    def take(self, idx) -> "SystemArrays":
        idx = np.asarray(idx)
        return SystemArrays(layout=self.layout, gravity=self.gravity, labels=[self.labels[i] for i in idx],
                            up=self.up, preload=self.preload, static_ratio=self.static_ratio,
                            mount_ratios=self.mount_ratios, **{f: getattr(self, f)[idx] for f in self._FIELDS})

    def copy(self) -> "SystemArrays":
        return SystemArrays(layout=self.layout, gravity=self.gravity, labels=list(self.labels), up=self.up,
                            preload=None if self.preload is None else self.preload.copy(),
                            static_ratio=self.static_ratio,
                            mount_ratios=None if self.mount_ratios is None else self.mount_ratios.copy(),
                            **{f: getattr(self, f).copy() for f in self._FIELDS})

    def static_ratios(self, default: float = DEFAULT_STATIC_RATIO, *, override: float | None = None) -> np.ndarray:
        """(m,) each mount's dynamic/static ratio, as :meth:`EngineSystem.static_ratios` gives it: the mount's
        own, else ``override`` (a command's ``--ratio``), else the file's, else ``default``."""
        r = float(default if self.static_ratio is None else self.static_ratio)
        if override is not None:
            r = float(check_ratio(override, self.layout.n_mounts))
        out = np.full(self.layout.n_mounts, r)
        if self.mount_ratios is not None:
            own = np.isfinite(self.mount_ratios)
            out[own] = self.mount_ratios[own]
        return out

    def content(self) -> np.ndarray:
        """(N, k) little-endian float64: every case's numbers, one row per case."""
        n = len(self)
        return np.ascontiguousarray(np.concatenate([getattr(self, f).reshape(n, -1) for f in self._FIELDS],
                                                   axis=1), dtype="<f8")

    def system(self, i: int, base: EngineSystem, *, title: str | None = None) -> EngineSystem:
        """Case ``i`` as an :class:`EngineSystem` (names, principal angles and cradle data from ``base``).

        Raises ModelError when the case is not physical (negative rate, indefinite inertia, ...).
        """
        if Layout.of(base) != self.layout:
            raise ModelError("base system has another layout than the arrays", field="base")
        bodies = []
        for j, b in enumerate(base.all_bodies):
            same = (self.mass[i, j] == b.mass and np.array_equal(self.inertia[i, j], b.inertia_array))
            bodies.append(RigidBody(mass=float(self.mass[i, j]), inertia=self.inertia[i, j], cg=self.cg[i, j],
                                    principal_angles_deg=b.principal_angles_deg if same else None, name=b.name,
                                    dofs=b.dofs))
        # everything the arrays do not hold (static ratios, curves, ...) from ``base``; a mount's axis
        # vectors are kept while its angles are the base's (they are its exact rotation), else dropped
        mounts = tuple(dataclasses.replace(
            m, position=self.positions[i, j], rates=self.rates[i, j], angles_deg=self.angles[i, j],
            viscous=self.viscous[i, j], structural=self.structural[i, j],
            **{f: self.__dict__[f][i, j] for f in ROTATIONAL},
            axes=m.axes if np.array_equal(self.angles[i, j], m.angles_deg) else None)
            for j, m in enumerate(base.mounts))
        label = self.labels[i] if i < len(self.labels) else ""
        return dataclasses.replace(
            base, body=bodies[0], bodies=tuple(bodies[1:]), mounts=mounts, gravity=self.gravity, up=self.up,
            title=title if title is not None else (f"{base.title} [{label}]" if label else base.title))


def _ratio_fields(system: EngineSystem) -> dict:
    """SystemArrays' ``static_ratio`` and ``mount_ratios`` of ``system`` (None where it has none)."""
    own = [m.static_ratio for m in system.mounts]
    return {"static_ratio": system.static_ratio,
            "mount_ratios": None if all(r is None for r in own)
            else np.array([np.nan if r is None else r for r in own], dtype=float)}


def check_ratio(ratio, n_mounts):
    """A positive finite scalar, or a (m,) float array of them; one value for all mounts -> that scalar."""
    r = np.asarray(ratio, dtype=float)
    if r.ndim == 1 and r.shape == (n_mounts,):
        if np.all(r == r[0]):
            r = r[0]
    elif r.ndim != 0:
        raise ModelError(f"expected one dynamic/static stiffness ratio or one per mount ({n_mounts}), "
                         f"got shape {r.shape}", field="ratio")
    if not (np.all(np.isfinite(r)) and np.all(r > 0)):
        raise ModelError(f"dynamic/static stiffness ratio must be positive, got {ratio!r}", field="ratio")
    return float(r) if r.ndim == 0 else r
