"""Design studies: a base system plus a DOE (full factorial or Latin hypercube)
over named parameters and/or a Monte Carlo tolerance study.

Study file (TOML)::

    base = "engine.toml"          # relative to the study file; or: example = "v6-diesel"
    name = "mount rate study"

    [doe]                         # optional
    type = "full-factorial"       # or "latin-hypercube" (then: samples = 50, seed = 1)
    [[doe.parameters]]
    name = "mount1.rates.compression"
    values = [180000.0, 223667.0, 260000.0]      # levels, absolute, in the base file's units
    [[doe.parameters]]
    name = "mount3.position.z"
    range = [0.40, 0.46]                          # latin hypercube: uniform in the range
    # or scale = [0.9, 1.1] (factors on the base value; levels or range)

    [monte_carlo]                 # optional; applied on top of every DOE point
    samples = 1000
    seed = 42
    distribution = "normal"       # or "uniform"
    rate_tolerance_percent = 15   # every mount rate; uniform: +-15 %; normal: 15 % = 3 sigma
    sigma_level = 3
    [[monte_carlo.parameters]]    # optional: tolerances of named parameters instead
    name = "engine.mass"
    tolerance_percent = 5

    [targets]                     # optional: share of cases meeting them is reported
    min_dominant_ke_percent = 80
    frequency_band_hz = [4.0, 20.0]

Parameter names are those of :mod:`engsim.parameters` (``engine.mass``,
``engine.inertia.xy``, ``mount1.rates.compression``, ``mount1.rates``,
``mount3.position.z``, ``mount2.angles_deg.y``, ``cradle.cg.z``, ...),
values in the units of the base file.  A vector name sets all its entries
(one value for all, or one list per level).  A study written with a name of
the former vocabulary (``mass``, ``mount1.rate.compression``, ``angle.y``)
is rejected with a message naming the new one.
"""

from __future__ import annotations

import hashlib
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from engsim.analysis.kernel import SystemArrays, check_physical
from engsim.errors import InputError, ModelError
from engsim.model.system import EngineSystem
from engsim.parameters import ParameterSet, resolve, scalar_names

__all__ = ["Study", "read_study"]


@dataclass
class Study:
    """A parsed study: its base system, the generated cases and the targets.

    ``parameters`` is the :class:`~engsim.parameters.ParameterSet` of every
    name the study varies; ``arrays`` holds the cases (the kernel's form).
    """

    name: str
    base: EngineSystem
    arrays: SystemArrays
    targets: dict
    path: str
    digest: str  # of the study file and base, part of every case key
    parameters: ParameterSet | None = None
    units: str = "SI"

    def __len__(self):
        return len(self.arrays)

    def system(self, i: int) -> EngineSystem:
        """Case ``i`` as an :class:`EngineSystem`."""
        return self.arrays.system(i, self.base)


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
        With file, line, field and how to fix it.
    """
    from engsim.examples import EXAMPLES, example_path
    from engsim.io import input_units, read_input
    from engsim.io.toml_input import load_toml_text
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(f"cannot read study file ({getattr(exc, 'strerror', None) or exc})", path=str(path)) from None
    doc = load_toml_text(text, str(path))
    lines = text.splitlines()

    def line_of(key, after=0):
        pat = re.compile(rf"\s*{re.escape(key)}\s*=")
        return next((i + 1 for i in range(after, len(lines)) if pat.match(lines[i])), None)

    def err(msg, fld, hint="", line=None):
        return InputError(msg, path=str(path), line=line or line_of(fld.split(".")[-1].split("[")[0]), field=fld,
                          hint=hint)

    def too_many(count, fld, what, line=None):
        """Refuse a study of more cases than MAX_STUDY_CASES before any is made."""
        from engsim.io.limits import MAX_STUDY_CASES
        if count > MAX_STUDY_CASES:
            raise err(f"{what} makes {count:,} cases, more than the limit of {MAX_STUDY_CASES:,} "
                      "(engsim.io.limits.MAX_STUDY_CASES: about 2 KB of memory per case while it runs)", fld,
                      "split the study into several files (other seeds or parameter ranges) and run them as "
                      "separate batches", line=line)

    unknown = set(doc) - {"base", "example", "name", "doe", "monte_carlo", "targets"}
    if unknown:
        raise err(f"unknown key(s) {sorted(unknown)}", sorted(unknown)[0],
                  "allowed: base, example, name, [doe], [monte_carlo], [targets]")
    if ("base" in doc) == ("example" in doc):
        raise err("give exactly one of 'base' (an input file) or 'example'", "base")
    if "base" in doc:
        if not isinstance(doc["base"], str):
            raise err("base must be a file name (a string)", "base")
        base_path = (path.parent / doc["base"]).resolve()
    else:
        if doc["example"] not in EXAMPLES:
            raise err(f"unknown example {doc['example']!r}", "example", f"available: {', '.join(EXAMPLES)}")
        base_path = example_path(doc["example"])
    base = read_input(base_path)
    base_text = base_path.read_bytes()
    units = input_units(base_path)
    arrays = SystemArrays.from_system(base)
    layout = arrays.layout

    # parameter tables are located by their [[...parameters]] header, in order
    def table_line(section, index):
        pat = re.compile(rf"^\s*\[\[\s*{re.escape(section)}\.parameters\s*\]\]")
        hits = [i for i, ln in enumerate(lines) if pat.match(ln)]
        return hits[index] if index < len(hits) else 0

    def named(entry, section, index):
        start = table_line(section, index)
        where = f"{section}.parameters[{index}]"
        if not isinstance(entry, dict):
            raise err("expected a table", where, line=start + 1)
        name = entry.get("name")
        try:
            slots = resolve(name, layout)
        except ModelError as exc:
            raise err(exc.message, f"{where}.name", exc.hint, line=line_of("name", start)) from None
        return name, slots, start, where

    rng_seed = None
    all_names = []
    doe = doc.get("doe")
    if doe is not None:
        if not isinstance(doe, dict):
            raise err("[doe] must be a table", "doe")
        bad = set(doe) - {"type", "parameters", "samples", "seed"}
        if bad:
            raise err(f"unknown key(s) {sorted(bad)} in [doe]", f"doe.{sorted(bad)[0]}",
                      "allowed: type, samples, seed, [[doe.parameters]]")
        kind = doe.get("type", "full-factorial")
        if kind not in ("full-factorial", "latin-hypercube"):
            raise err(f"unknown DOE type {kind!r}", "doe.type", "use full-factorial or latin-hypercube")
        params = doe.get("parameters", [])
        if not isinstance(params, list) or not params:
            raise err("[doe] has no [[doe.parameters]]", "doe.parameters", "add at least one parameter table")
        parsed = []
        for i, p in enumerate(params):
            name, slots, start, where = named(p, "doe", i)
            bad = set(p) - {"name", "values", "range", "scale"}
            if bad:
                raise err(f"unknown key(s) {sorted(bad)}", f"{where}.{sorted(bad)[0]}",
                          "allowed: name and one of values, range, scale", line=start + 1)
            keys = [k for k in ("values", "range", "scale") if k in p]
            if len(keys) != 1:
                raise err(f"parameter {name!r}: give exactly one of values, range or scale", f"{where}.values",
                          line=start + 1)
            key = keys[0]
            kline = line_of(key, start)
            try:
                vals = np.asarray(p[key], float)
            except (TypeError, ValueError):
                raise err(f"parameter {name!r}: {key} must be a list of numbers", f"{where}.{key}",
                          line=kline) from None
            ok_shape = vals.ndim == 1 or (vals.ndim == 2 and key == "values" and vals.shape[1] == len(slots))
            if not ok_shape or vals.shape[0] < 1 or not np.all(np.isfinite(vals)):
                hint = (f"one number per level, or a list of {len(slots)} per level" if len(slots) > 1
                        else "a list of finite numbers")
                raise err(f"parameter {name!r}: {key} must be a list of numbers", f"{where}.{key}", hint, line=kline)
            if kind == "latin-hypercube" and (vals.ndim != 1 or vals.size != 2):
                raise err(f"parameter {name!r}: a latin hypercube needs range = [lo, hi] or scale = [lo, hi]",
                          f"{where}.range", line=kline)
            if kind == "latin-hypercube" and vals[0] > vals[1]:
                raise err(f"parameter {name!r}: {key} = [lo, hi] with lo > hi", f"{where}.{key}",
                          "swap the two numbers", line=kline)
            parsed.append((name, slots, vals, key == "scale"))
            all_names.append(name)
        if kind == "full-factorial":
            if "samples" in doe:
                raise err("samples is for latin-hypercube; a full factorial runs every combination", "doe.samples")
            count = 1
            for _, _, v, _ in parsed:
                count *= len(v)  # Python integers: no overflow before the check
            too_many(count, "doe.parameters", "a full factorial of these levels", line=table_line("doe", 0) + 1)
            grids = np.meshgrid(*[np.arange(len(v)) for _, _, v, _ in parsed], indexing="ij")
            level = np.column_stack([g.ravel() for g in grids])  # (K, d) level indices
            points = [v[level[:, j]] for j, (_, _, v, _) in enumerate(parsed)]
        else:
            n = doe.get("samples")
            if not isinstance(n, int) or isinstance(n, bool) or n < 1:
                raise err("latin-hypercube needs samples = N (a positive integer)", "doe.samples")
            too_many(n, "doe.samples", "the latin hypercube")
            seed = doe.get("seed", 0)
            if not isinstance(seed, int) or isinstance(seed, bool) or seed < 0:
                raise err(f"seed must be a non-negative integer, got {seed!r}", "doe.seed")
            u = _latin_hypercube(n, len(parsed), np.random.default_rng(seed))
            points = [v[0] + u[:, j] * (v[1] - v[0]) for j, (_, _, v, _) in enumerate(parsed)]
        try:  # the parameter layer refuses an entry named twice (a vector name covers all its entries)
            ps = ParameterSet(base, [n for n, _, _, _ in parsed], units=units)
        except ModelError as exc:
            raise err(f"DOE {exc.message}", "doe.parameters.name", exc.hint) from None
        k = len(points[0])
        base_v = ps.as_vector()
        vec = np.repeat(base_v[None], k, axis=0)
        col = 0
        for (name, slots, vals, rel), pts in zip(parsed, points):
            cols = slice(col, col + len(slots))
            pts = pts if pts.ndim == 2 else pts[:, None]
            vec[:, cols] = base_v[cols] * pts if rel else np.broadcast_to(pts, (k, len(slots)))
            col += len(slots)
        labels = []
        for r in range(k):
            labels.append("doe " + ", ".join(
                f"{name}={'x' if rel else ''}{_fmt_level(pts[r])}"
                for (name, _, _, rel), pts in zip(parsed, points)))
        arrays = ps.to_arrays(vec, labels=labels)

    mc = doc.get("monte_carlo")
    if mc is not None:
        if not isinstance(mc, dict):
            raise err("[monte_carlo] must be a table", "monte_carlo")
        bad = set(mc) - {"samples", "seed", "distribution", "rate_tolerance_percent", "sigma_level", "parameters"}
        if bad:
            raise err(f"unknown key(s) {sorted(bad)} in [monte_carlo]", f"monte_carlo.{sorted(bad)[0]}",
                      "allowed: samples, seed, distribution, rate_tolerance_percent, sigma_level, "
                      "[[monte_carlo.parameters]]")
        n = mc.get("samples")
        if not isinstance(n, int) or isinstance(n, bool) or n < 1:
            raise err("monte_carlo needs samples = N (a positive integer)", "monte_carlo.samples")
        too_many(len(arrays) * n, "monte_carlo.samples",
                 "the Monte Carlo" + (f" ({n} samples of each of the {len(arrays)} DOE cases)" if len(arrays) > 1
                                      else ""))
        dist = mc.get("distribution", "normal")
        level = mc.get("sigma_level", 3.0)
        if dist not in ("normal", "uniform"):
            raise err(f"unknown distribution {dist!r}", "monte_carlo.distribution", "use normal or uniform")
        if not (_number(level) and level > 0):
            raise err(f"sigma_level must be a positive number, got {level!r}", "monte_carlo.sigma_level")
        seed = mc.get("seed", 0)
        if not isinstance(seed, int) or isinstance(seed, bool) or seed < 0:
            raise err(f"seed must be a non-negative integer, got {seed!r}", "monte_carlo.seed")
        rng = np.random.default_rng(seed)
        rng_seed = seed
        k = len(arrays)
        rep = arrays.take(np.repeat(np.arange(k), n))

        def factors(shape, tol):
            if dist == "uniform":
                f = 1 + rng.uniform(-tol / 100, tol / 100, shape)
            else:
                f = 1 + rng.normal(0.0, tol / 100 / level, shape)
            return np.clip(f, 1e-6, None)  # a normal tail never flips a sign

        def tolerance(value, fld, line=None):
            if not (_number(value) and 0 <= value < 100):
                raise err(f"tolerance must be a percentage in [0, 100), got {value!r}", fld, line=line)
            return float(value)

        mparams = mc.get("parameters")
        if mparams is not None:
            if "rate_tolerance_percent" in mc:
                raise err("give rate_tolerance_percent or [[monte_carlo.parameters]], not both",
                          "monte_carlo.rate_tolerance_percent")
            if not isinstance(mparams, list) or not mparams:
                raise err("[[monte_carlo.parameters]] is empty", "monte_carlo.parameters")
            names, tols = [], []
            for i, p in enumerate(mparams):
                name, slots, start, where = named(p, "monte_carlo", i)
                bad = set(p) - {"name", "tolerance_percent"}
                if bad or "tolerance_percent" not in p:
                    raise err(f"parameter {name!r}: give name and tolerance_percent", f"{where}.tolerance_percent",
                              line=start + 1)
                tols += [tolerance(p["tolerance_percent"], f"{where}.tolerance_percent",
                                   line_of("tolerance_percent", start))] * len(slots)
                names.append(name)
            try:
                mps = ParameterSet(base, names, units=units)
            except ModelError as exc:
                raise err(exc.message, "monte_carlo.parameters.name", exc.hint) from None
            vec = mps.from_arrays(rep)
            vec = vec * factors(vec.shape, np.array(tols))
            rep = mps.to_arrays(vec, base=rep, labels=rep.labels)
            all_names += names
        else:
            tol = tolerance(mc.get("rate_tolerance_percent", 15.0), "monte_carlo.rate_tolerance_percent")
            rep.rates = rep.rates * factors(rep.rates.shape, tol)
            all_names += [f"{m}.rates" for m in layout.mount_names]
        rep.labels = [f"{lab}; mc {i % n}" for i, lab in enumerate(rep.labels)]
        arrays = rep
    ok, reasons = check_physical(arrays)
    if not ok.all():
        i = int(np.flatnonzero(~ok)[0])
        raise err(f"case {i} ({arrays.labels[i]}) is not physical: {reasons[i]} "
                  f"({int(np.sum(~ok))} of {len(arrays)} cases)", "doe", "check the parameter values and ranges")
    targets = doc.get("targets", {})
    if not isinstance(targets, dict):
        raise err("[targets] must be a table", "targets")
    bad = set(targets) - {"min_dominant_ke_percent", "frequency_band_hz"}
    if bad:
        raise err(f"unknown target(s) {sorted(bad)}", "targets", "use min_dominant_ke_percent, frequency_band_hz")
    if "min_dominant_ke_percent" in targets and not (_number(targets["min_dominant_ke_percent"])
                                                    and 0 <= targets["min_dominant_ke_percent"] <= 100):
        raise err("min_dominant_ke_percent must be a number in [0, 100]", "min_dominant_ke_percent")
    if "frequency_band_hz" in targets:
        band = targets["frequency_band_hz"]
        if not (isinstance(band, list) and len(band) == 2 and all(_number(b) for b in band) and band[0] <= band[1]):
            raise err("frequency_band_hz must be [lo, hi] with lo <= hi", "frequency_band_hz")
    digest = hashlib.sha256(text.encode() + base_text + repr(rng_seed).encode()).hexdigest()
    scalars = _unique([s for n in all_names for s in scalar_names(n, layout)])
    params = ParameterSet(base, scalars, units=units) if scalars else None
    name = doc.get("name", path.stem)
    return Study(name=str(name), base=base, arrays=arrays, targets=targets, path=str(path), digest=digest,
                 parameters=params, units=units)


def _number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and np.isfinite(v)


def _fmt_level(v) -> str:
    v = np.atleast_1d(v)
    return f"{v[0]:.6g}" if v.size == 1 else "[" + ",".join(f"{x:.6g}" for x in v) + "]"


def _unique(names):
    seen, out = set(), []
    for n in names:
        if n not in seen:
            seen.add(n)
            out.append(n)
    return out
