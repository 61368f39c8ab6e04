"""Calibration without files: MeasuredMode and CalibrationParameter built in code, as the measured-data file's tables."""

from __future__ import annotations

import pytest

import engsim
from engsim.errors import ModelError, OptionError
from engsim.examples import example_path
from engsim.io import read_input
from engsim.io.measured import DEFAULT_SIGMA_FRACTION, CalibrationParameter, MeasuredMode, read_measured
from engsim.parameters import ParameterSet
from engsim.studies.calibrate import calibrate

RATE = "mount1.rates.lateral"


@pytest.fixture(scope="module")
def case():
    """The bundled V-6, and the modes of a copy whose mount1 lateral rate is 1.3 times the start's: an
    independent computation (engsim.solve of the copy), 1 % frequency sigmas as the file's default."""
    system = read_input(example_path("v6-diesel"))
    ps = ParameterSet(system, [RATE])
    start = float(ps.as_vector()[0])
    truth = 1.3 * start
    freqs = engsim.solve(ps.with_vector([truth])).frequencies_hz
    modes = [MeasuredMode(frequency_hz=float(f), sigma_hz=0.01 * float(f)) for f in freqs]
    param = CalibrationParameter(RATE, min=0.2 * start, max=5 * start, prior_sigma="50%")
    return system, start, truth, freqs, modes, param


def test_the_pinned_example_recovers_the_perturbed_rate(case):
    """With noise-free data and a prior, the fit is the linear-Gaussian posterior mean: the truth pulled toward
    the start by the share of the posterior variance in the prior's, ``(start - truth) * sigma_post^2 /
    sigma_prior^2`` (here about a third of the 30 % step: the six frequencies hardly see this one rate).
    The 1 % tolerance on that prediction covers the model's nonlinearity in the rate over the step (the
    linearization is taken at the solution); without the prior the truth itself comes back."""
    system, start, truth, _, modes, param = case
    cal = calibrate(system, modes=modes, parameters=[param])
    est = cal.parameters[0]
    assert est.name == RATE and est.start == pytest.approx(start)
    predicted = truth + (start - truth) * est.sigma ** 2 / (0.5 * start) ** 2
    assert est.value == pytest.approx(predicted, rel=0.01)
    assert abs(est.value - truth) < est.sigma  # within the posterior's 1-sigma of the truth
    free = calibrate(system, modes=modes, parameters=[CalibrationParameter(RATE, min=0.2 * start, max=5 * start)])
    assert free.parameters[0].value == pytest.approx(truth, rel=1e-6)


def test_the_objects_equal_the_measured_data_file(case, tmp_path):
    """The same modes and parameter written as a measured-data file and read by read_measured: the same fit."""
    system, start, _, freqs, modes, param = case
    text = "".join(f"[[modes]]\nfrequency_hz = {float(f)!r}\nsigma_hz = {0.01 * float(f)!r}\n" for f in freqs)
    text += f'[[calibration.parameters]]\nname = "{RATE}"\nmin = {0.2 * start!r}\nmax = {5 * start!r}\nprior_sigma = "50%"\n'
    (tmp_path / "measured.toml").write_text(text)
    md = read_measured(tmp_path / "measured.toml", system)
    a = calibrate(system, md)
    b = calibrate(system, modes=modes, parameters=[param])
    assert [m.frequency_hz for m in md.modes] == [m.frequency_hz for m in modes]
    assert [m.sigma_hz for m in md.modes] == [m.sigma_hz for m in modes]
    assert a.parameters == b.parameters
    assert [m.calibrated_hz for m in a.modes] == [m.calibrated_hz for m in b.modes]


def test_a_measured_mode_checks_itself_as_the_file_does():
    m = MeasuredMode(frequency_hz=4.17)
    assert m.sigma_hz == pytest.approx(DEFAULT_SIGMA_FRACTION * 4.17) and m.shape is None
    for kwargs, fld, text in [({"frequency_hz": -1.0}, "frequency_hz", "frequency must be positive"),
                              ({"frequency_hz": float("inf")}, "frequency_hz", "is not a finite number"),
                              ({"frequency_hz": 4.0, "sigma_hz": 0.0}, "sigma_hz", "must be positive"),
                              ({"frequency_hz": 4.0, "damping_ratio": 1.0}, "damping_ratio", ">= 0 and < 1"),
                              ({"frequency_hz": 4.0, "shape_sigma": 0.1}, "shape_sigma", "without a shape"),
                              ({"frequency_hz": "4"}, "frequency_hz", "expected a number")]:
        with pytest.raises(ModelError, match=text) as info:
            MeasuredMode(**kwargs)
        assert info.value.field == fld


def test_a_calibration_parameter_checks_itself_and_the_call_its_arguments(case):
    system, start, _, _, modes, param = case
    for kwargs, fld in [({"min": 2.0, "max": 1.0}, "min"), ({"min": 1.0, "max": 2.0, "prior_sigma": "-5%"}, "prior_sigma"),
                        ({"same_as": "mount2.rates.lateral", "prior_sigma": 5.0}, "prior_sigma"), ({"min": 1.0}, "max")]:
        with pytest.raises(ModelError) as info:
            CalibrationParameter(RATE, **kwargs)
        assert info.value.field == fld
    with pytest.raises(ModelError, match="outside") as info:  # the start value outside the bounds: needs the model
        calibrate(system, modes=modes, parameters=[CalibrationParameter(RATE, min=2 * start, max=3 * start)])
    assert info.value.field == "calibration.parameters[0].min"
    with pytest.raises(OptionError):
        calibrate(system)
    with pytest.raises(OptionError):
        calibrate(system, read_measured(example_path("v6-diesel").parent / "measured.toml", system), modes=modes,
                  parameters=[param])
