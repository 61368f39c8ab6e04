"""Design studies: a base system plus a DOE (full factorial or Latin hypercube)
over named parameters and/or a Monte Carlo tolerance study of the rates.

Study file (TOML)::

    base = "engine.toml"          # relative to the study file; or: example = "v6-diesel"
    name = "mount rate study"

    [doe]                         # optional
    type = "full-factorial"       # or "latin-hypercube" (then: samples = 50, seed = 1)
    [[doe.parameters]]
    name = "mount1.rate.compression"
    values = [180000.0, 223667.0, 260000.0]      # full factorial levels (absolute)
    [[doe.parameters]]
    name = "mount3.position.z"
    range = [0.40, 0.46]                          # latin hypercube: uniform in the range
    # or scale = [0.9, 1.1] (relative to the base value; levels or range)

    [monte_carlo]                 # optional; applied on top of every DOE point
    samples = 1000
    seed = 42
    distribution = "normal"       # or "uniform"
    rate_tolerance_percent = 15   # uniform: +-15 %; normal: 15 % = 3 sigma (sigma_level)
    sigma_level = 3

    [targets]                     # optional: share of cases meeting them is reported
    min_dominant_ke_percent = 80
    frequency_band_hz = [4.0, 20.0]

Parameter names: ``mass``; ``inertia.xx|yy|zz|xy|xz|yz`` (tensor entries);
``<mount>.rate.compression|lateral|foreaft`` or ``<mount>.rates`` (all three,
with ``scale`` only); ``<mount>.position.x|y|z`` (global, m);
``<mount>.angle.x|y|z`` (degrees).  ``<mount>`` is a mount name.
"""

from __future__ import annotations

import hashlib
import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from engsim.errors import InputError, ModelError
from engsim.model.system import EngineSystem, Mount, RigidBody

__all__ = ["Study", "CaseArrays", "read_study", "base_arrays", "system_from_arrays"]

_AXIS = {"x": 0, "y": 1, "z": 2}
_RATE = {"compression": 0, "lateral": 1, "foreaft": 2, "fore/aft": 2}
_INERTIA = {"xx": (0, 0), "yy": (1, 1), "zz": (2, 2), "xy": (0, 1), "xz": (0, 2), "yz": (1, 2)}


@dataclass
class CaseArrays:
    """Many variants of one base system as arrays (the vectorized form).

    mass (N,), inertia (N, 3, 3), cg (3,), positions (N, n, 3) global,
    rates (N, n, 3), angles (N, n, 3) degrees; ``labels`` (N,) text per case.
    """

    mass: np.ndarray
    inertia: np.ndarray
    cg: np.ndarray
    positions: np.ndarray
    rates: np.ndarray
    angles: np.ndarray
    labels: list = field(default_factory=list)

    def __len__(self):
        return len(self.mass)

    def content(self) -> np.ndarray:
        """(N, k) little-endian float64: every case's numbers, one row per case."""
        n = len(self.mass)
        return np.ascontiguousarray(np.concatenate(
            [self.mass.reshape(n, -1), self.inertia.reshape(n, -1), self.positions.reshape(n, -1),
             self.rates.reshape(n, -1), self.angles.reshape(n, -1)], axis=1), dtype="<f8")

    def take(self, idx):
        idx = np.asarray(idx)
        return CaseArrays(mass=self.mass[idx], inertia=self.inertia[idx], cg=self.cg, positions=self.positions[idx],
                          rates=self.rates[idx], angles=self.angles[idx], labels=[self.labels[i] for i in idx])


def base_arrays(system: EngineSystem, n: int = 1) -> CaseArrays:
    """``n`` copies of ``system`` as :class:`CaseArrays`."""
    rep = lambda a: np.repeat(np.asarray(a, float)[None], n, axis=0)  # noqa: E731
    return CaseArrays(mass=np.full(n, system.body.mass), inertia=rep(system.body.inertia), cg=np.array(system.body.cg),
                      positions=rep([m.position for m in system.mounts]), rates=rep([m.rates for m in system.mounts]),
                      angles=rep([m.angles_deg for m in system.mounts]), labels=["base"] * n)


def system_from_arrays(base: EngineSystem, arrays: CaseArrays, i: int) -> EngineSystem:
    """Case ``i`` as a full :class:`EngineSystem` (damping and names from ``base``)."""
    body = RigidBody(mass=float(arrays.mass[i]), inertia=arrays.inertia[i], cg=base.body.cg,
                     principal_angles_deg=None)
    mounts = tuple(Mount(position=arrays.positions[i, j], rates=arrays.rates[i, j], angles_deg=arrays.angles[i, j],
                         viscous=m.viscous, structural=m.structural, name=m.name) for j, m in enumerate(base.mounts))
    return EngineSystem(body=body, mounts=mounts, gravity=base.gravity, title=f"{base.title} [{arrays.labels[i]}]")


@dataclass
class Study:
    """A parsed study: its base system, the generated cases and the targets."""

    name: str
    base: EngineSystem
    arrays: CaseArrays
    targets: dict
    path: str
    digest: str  # of the study file and base, part of every case key

    def __len__(self):
        return len(self.arrays)


class _Param:
    def __init__(self, name, system, err):
        self.name = name
        mounts = {m.name: i for i, m in enumerate(system.mounts)}
        m = re.fullmatch(r"(mass)|inertia\.(xx|yy|zz|xy|xz|yz)|([^.]+)\.(rates|rate|position|angle)(?:\.([a-z/]+))?", name)
        if not m:
            raise err(f"unknown parameter name {name!r}", "name",
                      "use mass, inertia.xx, <mount>.rate.compression, <mount>.rates, <mount>.position.z or <mount>.angle.y")
        self.kind = "mass" if m.group(1) else ("inertia" if m.group(2) else m.group(4))
        if self.kind == "inertia":
            self.index = _INERTIA[m.group(2)]
        elif self.kind in ("rates", "rate", "position", "angle"):
            if m.group(3) not in mounts:
                raise err(f"unknown mount {m.group(3)!r} in {name!r}", "name",
                          f"mounts are {', '.join(mounts)}")
            self.mount = mounts[m.group(3)]
            comp = m.group(5)
            if self.kind == "rates":
                if comp:
                    raise err(f"{name!r}: 'rates' scales all three rates; use rate.compression etc. for one", "name")
                self.index = None
            else:
                table = _RATE if self.kind == "rate" else _AXIS
                if comp not in table:
                    raise err(f"{name!r}: component must be one of {', '.join(table)}", "name")
                self.index = table[comp]

    def apply(self, arrays, values, relative):
        v = np.asarray(values, float)
        if self.kind == "mass":
            arrays.mass[:] = arrays.mass * v if relative else v
        elif self.kind == "inertia":
            i, j = self.index
            new = arrays.inertia[:, i, j] * v if relative else v
            arrays.inertia[:, i, j] = new
            arrays.inertia[:, j, i] = new
        elif self.kind == "rates":
            arrays.rates[:, self.mount, :] *= v[:, None]
        else:
            arr = {"rate": arrays.rates, "position": arrays.positions, "angle": arrays.angles}[self.kind]
            arr[:, self.mount, self.index] = arr[:, self.mount, self.index] * v if relative else v


def _latin_hypercube(n, d, rng):
    u = (rng.random((n, d)) + np.arange(n)[:, None]) / n
    for j in range(d):
        u[:, j] = u[rng.permutation(n), j]
    return u


def read_study(path) -> Study:
    """Parse a study file and generate its cases.

    Raises
    ------
    InputError
        With file, field and how to fix it.
    """
    from engsim.examples import EXAMPLES, example_path
    from engsim.io import read_input
    path = Path(path)
    from engsim.io.toml_input import load_toml_text
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise InputError(f"cannot read study file ({exc.strerror})", path=str(path)) from None
    doc = load_toml_text(text, str(path))

    def err(msg, fld, hint=""):
        line = next((i + 1 for i, ln in enumerate(text.splitlines()) if re.match(rf"\s*{re.escape(fld.split('.')[-1])}\s*=", ln)), None)
        return InputError(msg, path=str(path), line=line, field=fld, hint=hint)

    unknown = set(doc) - {"base", "example", "name", "doe", "monte_carlo", "targets"}
    if unknown:
        raise err(f"unknown key(s) {sorted(unknown)}", sorted(unknown)[0],
                  "allowed: base, example, name, [doe], [monte_carlo], [targets]")
    if ("base" in doc) == ("example" in doc):
        raise err("give exactly one of 'base' (an input file) or 'example'", "base")
    if "base" in doc:
        base_path = (path.parent / doc["base"]).resolve()
        base = read_input(base_path)
        base_text = base_path.read_bytes()
    else:
        if doc["example"] not in EXAMPLES:
            raise err(f"unknown example {doc['example']!r}", "example", f"available: {', '.join(EXAMPLES)}")
        base = read_input(example_path(doc["example"]))
        base_text = example_path(doc["example"]).read_bytes()

    arrays = base_arrays(base, 1)
    rng_seed = None
    doe = doc.get("doe")
    if doe is not None:
        kind = doe.get("type", "full-factorial")
        params = doe.get("parameters", [])
        if not params:
            raise err("[doe] has no [[doe.parameters]]", "doe.parameters", "add at least one parameter table")
        parsed = []
        for p in params:
            pr = _Param(p.get("name", ""), base, lambda msg, f, hint="": err(msg, f"doe.parameters.{f}", hint))
            keys = [k for k in ("values", "range", "scale") if k in p]
            if len(keys) != 1:
                raise err(f"parameter {pr.name!r}: give exactly one of values, range or scale", "doe.parameters.values")
            vals = np.asarray(p[keys[0]], float)
            if vals.ndim != 1 or vals.size < 1 or not np.all(np.isfinite(vals)):
                raise err(f"parameter {pr.name!r}: {keys[0]} must be a list of numbers", "doe.parameters." + keys[0])
            if kind == "latin-hypercube" and vals.size != 2:
                raise err(f"parameter {pr.name!r}: a latin hypercube needs range = [lo, hi] or scale = [lo, hi]",
                          "doe.parameters.range")
            if pr.kind == "rates" and keys[0] != "scale":
                raise err(f"parameter {pr.name!r}: scales all three rates, so give scale = [...]", "doe.parameters.scale")
            parsed.append((pr, vals, keys[0] == "scale"))
        if kind == "full-factorial":
            grids = np.meshgrid(*[v for _, v, _ in parsed], indexing="ij")
            points = np.column_stack([g.ravel() for g in grids])
        elif kind == "latin-hypercube":
            n = doe.get("samples")
            if not isinstance(n, int) or n < 1:
                raise err("latin-hypercube needs samples = N (a positive integer)", "doe.samples")
            u = _latin_hypercube(n, len(parsed), np.random.default_rng(doe.get("seed", 0)))
            points = np.column_stack([v[0] + u[:, j] * (v[1] - v[0]) for j, (_, v, _) in enumerate(parsed)])
        else:
            raise err(f"unknown DOE type {kind!r}", "doe.type", "use full-factorial or latin-hypercube")
        arrays = base_arrays(base, len(points))
        for j, (pr, _, rel) in enumerate(parsed):
            pr.apply(arrays, points[:, j], rel)
        arrays.labels = ["doe " + ", ".join(f"{pr.name}={'x' if rel else ''}{v:.6g}" for (pr, _, rel), v in zip(parsed, row))
                         for row in points]

    mc = doc.get("monte_carlo")
    if mc is not None:
        n = mc.get("samples")
        if not isinstance(n, int) or n < 1:
            raise err("monte_carlo needs samples = N (a positive integer)", "monte_carlo.samples")
        tol = mc.get("rate_tolerance_percent", 15.0)
        dist = mc.get("distribution", "normal")
        level = mc.get("sigma_level", 3.0)
        if not (isinstance(tol, (int, float)) and 0 <= tol < 100):
            raise err(f"rate_tolerance_percent must be in [0, 100), got {tol!r}", "monte_carlo.rate_tolerance_percent")
        if dist not in ("normal", "uniform"):
            raise err(f"unknown distribution {dist!r}", "monte_carlo.distribution", "use normal or uniform")
        rng = np.random.default_rng(mc.get("seed", 0))
        rng_seed = mc.get("seed", 0)
        k = len(arrays)
        rep = arrays.take(np.repeat(np.arange(k), n))
        shape = rep.rates.shape
        if dist == "uniform":
            factor = 1 + rng.uniform(-tol / 100, tol / 100, shape)
        else:
            factor = 1 + rng.normal(0.0, tol / 100 / level, shape)
        rep.rates = rep.rates * np.clip(factor, 1e-6, None)
        rep.labels = [f"{lab}; mc {i % n}" for i, lab in enumerate(rep.labels)]
        arrays = rep
    for i in range(0, len(arrays), max(1, len(arrays) // 50)):  # validate a sample of the cases cheaply
        try:
            system_from_arrays(base, arrays, i)
        except ModelError as exc:
            raise InputError(f"case {i} ({arrays.labels[i]}) is not physical: {exc.message}", path=str(path),
                             field="doe", hint="check the parameter values") from None
    targets = doc.get("targets", {})
    bad = set(targets) - {"min_dominant_ke_percent", "frequency_band_hz"}
    if bad:
        raise err(f"unknown target(s) {sorted(bad)}", "targets", "use min_dominant_ke_percent, frequency_band_hz")
    digest = hashlib.sha256(text.encode() + base_text + repr(rng_seed).encode()).hexdigest()
    return Study(name=doc.get("name", path.stem), base=base, arrays=arrays, targets=targets, path=str(path),
                 digest=digest)
