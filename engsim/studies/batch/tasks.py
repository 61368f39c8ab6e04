"""What a batch's case runs, and its key: the options, the task, the run of one case.

A case's key hashes its content (a file's bytes, or a study's digest and index) with the options'
JSON record (:meth:`BatchOptions.record`), so a resumed batch knows what is done.  The case's
verification and videos are not computed here: :class:`BatchOptions` carries a verifier and a renderer,
module-level callables handed in by the caller (:func:`engsim.workflows.batch.run_batch` hands in
MuJoCo's), so that this layer needs no simulator and the callables pickle for process pools and Dask.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from engsim.analysis import kernel
from engsim.model.system import dof_names
from engsim.util.version import ENGSIM_VERSION

__all__ = ["BatchOptions", "CaseTask", "run_case", "file_tasks", "study_tasks", "lazy_study_tasks", "study_keys",
           "study_key_prefix",
           "case_key", "options_digest", "record_labels", "summary_fields", "quantity_fields", "check_callables"]


@dataclass(frozen=True)
class BatchOptions:
    """What every case of a batch runs.

    Attributes
    ----------
    ratio : float or None
        Dynamic / static stiffness ratio of the static deflection, which replaces the file's
        ``static_ratio`` but not a mount's own (:meth:`EngineSystem.static_ratios`, as
        :func:`engsim.solve`); None: each file's, else 1.4.
    verify : object or None
        The options of the per-case cross-validation (:class:`engsim.sim.verify.VerifyOptions`: backend,
        tolerance, timestep, integrator, ...), handed to ``verifier``; ``None``: the analytic solve only.
    animate : bool
        Also write the mode videos of each case under ``<outdir>/videos/<key>/`` (with ``renderer``).
    outdir : str
        The results folder (where ``animate`` writes).
    case : str or None
        Run every case at the operating point of this load case (issue 11): the frequencies and KE of
        the whole dynamic tangent there (:func:`engsim.analysis.operating_point.solve_at`); verify and
        animate work on the tangent system.  Studies then run case by case (not vectorized).
    verifier : callable or None
        ``verifier(system, verify) -> dict``: the case's verification record (``passed``, ``failures``,
        the largest errors).  A module-level function, so that it pickles for a process pool or Dask;
        :func:`engsim.workflows.batch.verify_case` is MuJoCo's.  Not part of :meth:`record`.
    renderer : callable or None
        ``renderer(system, folder)``: writes the case's mode videos into ``folder``
        (:func:`engsim.workflows.batch.render_case`).  Not part of :meth:`record`.
    """

    ratio: "float | None" = None
    verify: object = None
    animate: bool = False
    outdir: str = ""
    case: "str | None" = None
    verifier: object = None
    renderer: object = None

    def __post_init__(self):
        if self.ratio is None:
            return
        if not (isinstance(self.ratio, (int, float)) and np.isfinite(self.ratio) and self.ratio > 0):
            from engsim.errors import OptionError
            raise OptionError(f"ratio must be a positive number, got {self.ratio!r}")
        object.__setattr__(self, "ratio", float(self.ratio))

    def record(self) -> dict:
        """The options as JSON (part of every case key and record)."""
        out = {"verify": self.verify is not None, "animate": bool(self.animate), "ratio": self.ratio}
        if self.verify is not None:
            for f in dataclasses.fields(self.verify):
                if f.name not in ("geometry", "threads"):  # visuals and threads do not change a result
                    out[f.name if f.name not in ("ratio",) else "verify_ratio"] = getattr(self.verify, f.name)
        if self.animate:
            out["outdir"] = self.outdir
        if self.case is not None:
            out["case"] = self.case
        return out


@dataclass(frozen=True)
class CaseTask:
    """One case: where it comes from and what to run. ``system`` or ``path``.

    ``options`` is the JSON record of ``run`` (:meth:`BatchOptions.record`).  ``quantities``: a study's
    forced-response quantities (:class:`~engsim.studies.optimize.forced.ForcedQuantity`), evaluated on the
    case's model into its record's ``quantities`` (``crank_train``: the base input's, for the order force).
    """

    key: str
    source: str
    label: str
    options: dict
    system: object = None
    path: str | None = None
    run: BatchOptions = BatchOptions()
    quantities: tuple = ()
    crank_train: object = None


def options_digest(options: dict) -> bytes:
    """sha256 of the options' JSON record (keys sorted): the options' part of every case key."""
    return hashlib.sha256(json.dumps(options, sort_keys=True).encode()).digest()


def case_key(content: bytes, options: dict, digest: bytes | None = None) -> str:
    """The key of a file's case: 24 hex digits of the hash of its content and the options."""
    h = hashlib.sha256(content)
    h.update(digest or options_digest(options))
    return h.hexdigest()[:24]


def study_key_prefix(study, options) -> str:
    """The first 16 hex digits of every case key of a study: its digest (its file, base file and seed, which
    fix every case), the options and the version; case i's key is this and i in 8 hex digits."""
    return hashlib.sha256(study.digest.encode() + options_digest(options) + ENGSIM_VERSION.encode()).hexdigest()[:16]


def study_keys(study, options) -> list:
    """Case i of a study: :func:`study_key_prefix`, then i; 24 hex digits like a file case's key (no
    per-case hashing of 1e5 rows)."""
    h = study_key_prefix(study, options)
    return [f"{h}{i:08x}" for i in range(len(study))]


def record_labels(layout) -> tuple:
    """DOF names of records, the free DOF only (those of the modes' kinetic-energy columns): ``X ... THETAZ``
    for one body, ``engine.X ...`` for several."""
    names = dof_names(layout.body_names, bare_single_body=True)
    free = getattr(layout, "free", None)
    return names if free is None else tuple(names[i] for i in free)


def summary_fields(freq, ke, static, layout) -> dict:
    """A solved case's fields of its record: frequencies, dominant DOF and its KE share, static deflection."""
    dom = np.argmax(ke, axis=-1)
    names = record_labels(layout)
    rec = {"frequencies_hz": [float(f) for f in freq],
           "dominant_dof": [names[j] for j in dom],
           "dominant_ke_percent": [float(ke[i, j]) for i, j in enumerate(dom)],
           "static_cg": [float(v) for v in static[:6]]}
    if layout.n_bodies > 1:
        rec["static"] = [float(v) for v in static]
    return rec


def run_case(task: CaseTask) -> dict:
    """Run one case; never raises: failures are returned with their error."""
    t0 = time.perf_counter()
    rec = {"key": task.key, "source": task.source, "label": task.label, "options": task.options}
    try:
        from engsim.analysis.linear import check_system
        from engsim.io import read_input
        from engsim.analysis.solution import solve
        check_callables(task.run)
        system = task.system if task.system is not None else read_input(task.path, check=check_system)
        if task.run.case is not None:
            from engsim.analysis.operating_point import solve_at
            sol, _ = solve_at(system, task.run.case, ratio=task.run.ratio)
            system = sol.system  # the tangent system, for verify and animate
        else:
            sol = solve(system, ratio=task.run.ratio)
        rec.update(summary_fields(sol.frequencies_hz, sol.kinetic_energy_percent, sol.static.x,
                                   kernel.Layout.of(system)))
        if task.quantities:
            rec["quantities"] = quantity_fields(system, task.quantities, task.crank_train)
        if task.run.verify is not None:
            rec["verify"] = task.run.verifier(system, task.run.verify)
        if task.run.animate:
            outdir = Path(task.run.outdir) / "videos" / task.key
            task.run.renderer(system, outdir)
            rec["videos"] = str(outdir)
        rec["status"] = "ok"
    except Exception as exc:  # a failing case is a result, not the end of the batch
        rec["status"] = "failed"
        rec["error"] = f"{type(exc).__name__}: {' '.join(str(exc).split())}"
    rec["seconds"] = time.perf_counter() - t0
    return rec


def quantity_fields(system, quantities, crank_train=None) -> dict:
    """A case's forced-response quantities by result column (:func:`engsim.studies.design.quantity_columns`):
    N or Hz, each from :func:`engsim.studies.optimize.forced.evaluate` on the case's model."""
    from engsim.studies.design import quantity_columns
    from engsim.studies.optimize.forced import evaluate
    return {c: evaluate(system, q, crank_train=crank_train) for c, q in zip(quantity_columns(quantities), quantities)}


def check_callables(run: BatchOptions):
    """Refuse options that ask for a verification without a verifier, or videos without a renderer.

    Raises
    ------
    OptionError
        Naming what to pass (:func:`engsim.workflows.batch.run_batch` hands in MuJoCo's).
    """
    from engsim.errors import OptionError
    if run.verify is not None and not callable(run.verifier):
        raise OptionError("verify=True needs a verifier: use engsim.workflows.batch.run_batch (MuJoCo's), or pass "
                          "verifier= (a module-level function verifier(system, options) -> dict)")
    if run.animate and not callable(run.renderer):
        raise OptionError("animate=True needs a renderer: use engsim.workflows.batch.run_batch (MuJoCo's), or pass "
                          "renderer= (a module-level function renderer(system, folder))")


def file_tasks(paths, run: BatchOptions) -> list:
    """A CaseTask per input file (read when it runs; a file that cannot be read is a failed case)."""
    options = run.record()
    tasks = []
    for p in paths:
        p = Path(p)
        try:
            content = p.read_bytes()
        except OSError:
            content = b""
        tasks.append(CaseTask(key=case_key(p.name.encode() + b"\0" + content, options), source=str(p), label=p.name,
                              options=options, path=str(p), run=run))
    return tasks


def study_tasks(study, run: BatchOptions) -> list:
    """A CaseTask per case of ``study``, each with its system made (see :func:`run_batch` for the lazy form)."""
    options = run.record()
    out = []
    for i, key in enumerate(study_keys(study, options)):
        out.append(CaseTask(key=key, source=study.path, label=study.arrays.labels[i], options=options,
                            system=study.system(i), run=run, quantities=study.quantities,
                            crank_train=study.crank_train))
    return out


def lazy_study_tasks(study, run: BatchOptions, makers: dict) -> list:
    """:func:`study_tasks` without the systems: each is made when its case is handed to the executor
    (``makers``: key -> (study, index)); a study of many cases run one by one (verified, animated, at a load case) holds keys,
    not 6 KB models, and starts at once."""
    options = run.record()
    out = []
    for i, key in enumerate(study_keys(study, options)):
        out.append(CaseTask(key=key, source=study.path, label=study.arrays.labels[i], options=options, run=run,
                            quantities=study.quantities, crank_train=study.crank_train))
        makers[key] = (study, i)
    return out

