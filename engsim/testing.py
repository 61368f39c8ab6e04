"""Helpers for users' own test suites (pytest or unittest).

    from engsim.testing import assert_cross_validated
    def test_my_mounts():
        assert_cross_validated("designs/my_engine.toml", rtol=1e-3)
"""

from __future__ import annotations

from pathlib import Path

from engsim.model.system import EngineSystem

__all__ = ["assert_cross_validated"]


def assert_cross_validated(model, *, rtol: float = 1e-3, mounts: str = "tendon", **options):
    """Run :func:`engsim.sim.verify.verify` and fail with its table when a check fails.

    Parameters
    ----------
    model : EngineSystem or path
        A system of any number of bodies, or a legacy/TOML input file.
    rtol : float
        Pass threshold on the relative frequency error.
    options
        Fields of :class:`engsim.sim.verify.VerifyOptions` (timestep, integrator, ...).

    Returns
    -------
    VerifyResult
        When every check passed.
    """
    from engsim.workflows.inputs import read_input
    from engsim.report.verify import format_table
    from engsim.sim.verify import verify
    system = model if isinstance(model, EngineSystem) else read_input(Path(model))
    result = verify(system, mounts=mounts, rtol=rtol, **options)
    if not result.passed:
        raise AssertionError("engsim cross-validation failed\n" + format_table(result))
    return result
