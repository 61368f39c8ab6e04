"""A batch of verifications: :func:`engsim.studies.batch.run_batch` handed MuJoCo's verifier."""

from engsim.studies.batch import run_batch

__all__ = ["run_batch"]
