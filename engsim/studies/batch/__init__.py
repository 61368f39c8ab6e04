"""Batch runs: many cases (input files, design studies), on one machine or a Dask cluster.

The batch is written once against :class:`Executor`; :class:`LocalExecutor` (a process pool, or
in-process with one worker) and :class:`DaskExecutor` (``dask.distributed``, optional extra) are its two
implementations.  Results stream to ``results.jsonl`` (one whole JSON line per case, appended and flushed
as each finishes, fsync'ed at the end) keyed by a hash of the case's content and options, so
``resume=True`` skips what is done and a killed batch loses nothing but the cases in flight.
Analytic-only studies skip the executor: their cases are assembled and solved in numpy batches,
formatted in whole columns, and (in a fresh run of one study) generated, written, hashed and summarized
chunk by chunk, in memory that does not grow with the number of cases; ``results="summary"`` writes the
summary alone.  A study that moves the mounts' dynamic-model parameters or reports forced-response
quantities (``[[quantities]]``) runs case by case on the executor, each case's model rebuilt with its
values, its quantities in the line's ``quantities``, the summary's columns and ``quantity_stats``.

This layer runs no simulation: a case's verification and videos are callables handed in
(``verifier=``, ``renderer=``); :func:`engsim.workflows.batch.run_batch` hands in MuJoCo's.

- :mod:`engsim.studies.batch.tasks` -- the options, a case's task and key, the run of one case
- :mod:`engsim.studies.batch.executors` -- where the cases run: a local process pool or Dask
- :mod:`engsim.studies.batch.results` -- the resumable results store (``results.jsonl``, locks, claims)
- :mod:`engsim.studies.batch.vectorized` -- analytic-only studies solved and formatted in numpy chunks
- :mod:`engsim.studies.batch.table` -- the results in columns and their statistics
- :mod:`engsim.studies.batch.summaries` -- ``summary.csv``, ``summary.parquet``, ``summary.json`` (streamed or whole)
- :mod:`engsim.studies.batch.stream` -- a fresh run of one analytic study in chunks (``results="full"|"summary"``)
- :mod:`engsim.studies.batch.runner` -- :func:`run_batch` and :func:`case_systems`
"""

from engsim.studies.batch.executors import MAX_LOCAL_WORKERS, DaskExecutor, Executor, LocalExecutor, make_executor
from engsim.studies.batch.results import ResultsFile
from engsim.studies.batch.runner import BatchSummary, BatchWriteError, case_systems, run_batch
from engsim.studies.batch.summaries import SUMMARY_FILES
from engsim.studies.batch.table import summarize
from engsim.studies.batch.tasks import BatchOptions, CaseTask, file_tasks, run_case, study_tasks
from engsim.studies.batch.vectorized import ANALYTIC_CHUNK

__all__ = ["BatchOptions", "CaseTask", "run_case", "Executor", "LocalExecutor", "DaskExecutor", "make_executor",
           "ResultsFile", "file_tasks", "study_tasks", "run_batch", "summarize",
           "BatchSummary", "BatchWriteError", "ANALYTIC_CHUNK", "case_systems", "MAX_LOCAL_WORKERS", "SUMMARY_FILES"]
