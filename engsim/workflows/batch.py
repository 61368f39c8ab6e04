"""A batch of verifications: :func:`engsim.studies.batch.run_batch` handed MuJoCo's verifier and renderer.

The studies layer runs no simulation; this task binds the MuJoCo side to it: :func:`verify_case`
(:func:`engsim.sim.verify.verify`, one rollout thread per case) and :func:`render_case`
(:func:`engsim.render.video.animate_all`).  Both are module-level functions, so that they pickle for
the local process pool and Dask workers; MuJoCo is imported only when a case calls them.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

from engsim.studies import batch
from engsim.studies.batch import BatchOptions, BatchSummary, Executor

__all__ = ["run_batch", "verify_case", "render_case"]


def verify_case(system, options) -> dict:
    """The verification record of one case: MuJoCo's cross-validation with ``options``
    (:class:`engsim.sim.verify.VerifyOptions`), one rollout thread (within a batch the cases run in
    parallel): passed, failures and the largest errors of its modes, static deflection and damping."""
    from engsim.sim.verify import verify
    res = verify(system, dataclasses.replace(options, threads=1))
    d = res.to_dict()
    return {"passed": res.passed, "failures": res.failures,
            "max_rel_error": max(abs(m["rel_error"]) for m in d["modes"]),
            "max_blind_rel_error": max(abs(m["blind_rel_error"]) for m in d["modes"]),
            "min_mac": min(m["mac"] for m in d["modes"]),
            "static_rel_error": max(d["static"]["translation_rel_error"], d["static"]["rotation_rel_error"]),
            "damping_rel_error": max(d["damping"]["rel_error"])}


def render_case(system, folder) -> None:
    """The mode videos of one case in ``folder`` (``mode1.mp4`` ...; 640 x 360, 24 fps, two cycles)."""
    from engsim.render import video as render
    render.animate_all(system, Path(folder), options=render.RenderOptions(width=640, height=360, fps=24, cycles=2),
                       combined=False)


def run_batch(outdir, *, files=(), studies=(), options: BatchOptions | None = None, verify: bool = False,
              animate: bool = False, mounts: str = "tendon", ratio: "float | None" = None, rtol: float = 1e-3,
              executor: Executor | None = None, resume: bool = False, overwrite: bool = False,
              progress=None, results: str = "full") -> BatchSummary:
    """Run a batch and write ``results.jsonl``, ``summary.csv`` (+ ``summary.parquet``
    with pyarrow) and ``summary.json`` into ``outdir``, verifying and animating with MuJoCo.

    ``options`` says what each case runs; without it, ``verify``/``mounts``/``rtol``
    (the MuJoCo check with those options), ``animate`` and ``ratio`` build one.
    ``resume=True`` keeps the results already in ``outdir`` and runs the rest; ``overwrite=True``
    replaces them; without either, a folder that holds results is refused.
    ``progress(done, failed, total, rate)`` is called as cases finish.  ``results="summary"`` writes
    ``summary.json`` alone (a fresh run of one analytic study; see
    :func:`engsim.studies.batch.run_batch`).  The verifier and renderer
    of ``options``, when it has them, are kept; else :func:`verify_case` and :func:`render_case`.

    Raises
    ------
    InputError
        The folder already holds results and neither ``resume`` nor ``overwrite`` was given (it names
        the folder and how many results it holds).
    OptionError
        Both ``resume`` and ``overwrite``; the folder in use by another batch.
    BatchWriteError
        A file could not be written while the batch ran (a full disk): an ``OSError`` naming the file
        (:class:`engsim.studies.batch.BatchWriteError`); what finished is kept, and ``resume=True``
        continues where it stopped.
    """
    if options is None:
        vopts = None
        if verify:
            from engsim.sim.verify import VerifyOptions
            vopts = VerifyOptions(mounts=mounts, rtol=float(rtol), ratio=None if ratio is None else float(ratio))
        options = BatchOptions(ratio=ratio, verify=vopts, animate=animate)
    options = dataclasses.replace(options, verifier=options.verifier or verify_case,
                                  renderer=options.renderer or render_case)
    return batch.run_batch(outdir, files=files, studies=studies, options=options, executor=executor, resume=resume,
                           overwrite=overwrite, progress=progress, results=results)
