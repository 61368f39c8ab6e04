"""The simulation side's shared tables (engsim.sim.integrator, engsim.sim.elements): one home each."""

import numpy as np
import pytest

from engsim.errors import OptionError
from engsim.model.system import AXIS_NAMES
from engsim.render import video
from engsim.sim import curves, elements, hydro, integrator, spec, transient, verify


def _rk4_gain(z):
    return abs(1 + z + z ** 2 / 2 + z ** 3 / 6 + z ** 4 / 24)


def test_the_stability_table_holds_the_exact_limits_and_the_margin_covers_damped_poles():
    assert integrator.STABILITY_LIMIT["RK4"] == pytest.approx(2 * np.sqrt(2), rel=1e-15)
    assert _rk4_gain(1j * integrator.STABILITY_LIMIT["RK4"]) == pytest.approx(1.0, abs=1e-12)
    assert integrator.STABILITY_LIMIT["Euler"] == 2.0
    allowed = integrator.stability_limit("RK4")
    assert allowed == pytest.approx(integrator.STABILITY_MARGIN * 2 * np.sqrt(2))
    # every pole of that size in the left half plane, whatever its angle, is stable (the margin is what makes
    # one number serve undamped modes, damped modes and an overdamped Maxwell node alike)
    angles = np.linspace(np.pi / 2, np.pi, 2001)
    assert max(_rk4_gain(allowed * np.exp(1j * a)) for a in angles) <= 1.0
    assert integrator.stability_limit("implicitfast") is None
    assert not integrator.beyond_stability(1e9, 1.0, "implicit")
    # every user of the table reads the same object
    assert verify.STABILITY_LIMIT is integrator.STABILITY_LIMIT


def test_one_step_limit_for_every_run():
    assert verify.MAX_VERIFY_STEPS == transient.MAX_TRANSIENT_STEPS == video.MAX_SIMULATED_STEPS \
        == integrator.MAX_STEPS


def test_timestep_checks_name_the_parameter_not_a_flag():
    with pytest.raises(OptionError, match=r"^timestep=0\.05: timestep 0\.05 s is too large") as err:
        integrator.check_timestep(2 * np.pi * 100.0, 0.05, "RK4")
    assert "--" not in str(err.value)
    with pytest.raises(OptionError, match="timestep must be a positive number of seconds, got 0"):
        integrator.check_step_size(0)
    with pytest.raises(OptionError, match="timestep must be a positive"):
        transient.TransientOptions(timestep=-1.0)
    assert integrator.steps_for(1.0, 0.3) == 4 and integrator.steps_for(1.0, 0.3, decimate=3) == 6


def test_the_mjcf_axis_tags_come_from_the_model_names_by_one_mapping():
    assert tuple(elements.MJCF_AXIS_TAG) == AXIS_NAMES == ("compression", "lateral", "fore_aft")
    assert elements.AXIS_TAGS == ("compression", "lateral", "foreaft")  # the files' spelling, byte for byte
    assert spec.AXIS_NAMES is curves.AXIS_TAGS is hydro.TAGS is elements.AXIS_TAGS
    assert spec.ANCHOR_LENGTH == curves.ANCHOR_LENGTH == elements.ANCHOR_LENGTH
