"""The fast float-to-text path of batch outputs: every number reads back to the identical double."""

import json

import numpy as np
import pytest

from engsim.studies import numtext


def _hostile_values(rng, n=2000):
    """Floats over the whole double range: random bit patterns (finite), powers of ten, tiny and huge."""
    bits = rng.integers(0, 2**63, size=n, dtype=np.uint64) | (rng.integers(0, 2, size=n, dtype=np.uint64) << 63)
    x = bits.view(np.float64)
    x = x[np.isfinite(x)]
    extra = np.array([0.0, -0.0, 5e-324, -5e-324, 2.2250738585072014e-308, 1.7976931348623157e308, 1e16, 1e-5,
                      1e-4, 0.1, 1 / 3, 100000.0, 123456789012345680.0, 4.469, -7.25e-7])
    return np.concatenate([x, extra, 10.0 ** np.arange(-300, 300, 7)])


@pytest.mark.parametrize("accelerated", [True, False])
def test_rows_read_back_exactly(monkeypatch, accelerated):
    if accelerated and numtext._orjson is None:
        pytest.fail("orjson is not installed: pip install -e '.[test]' (the [speed] extra)")
    if not accelerated:
        monkeypatch.setattr(numtext, "_orjson", None)
    rng = np.random.default_rng(7)
    x = _hostile_values(rng)
    x = x[: len(x) // 6 * 6].reshape(-1, 6)
    rows = numtext.float_rows(x)
    assert len(rows) == len(x)
    back = np.array([json.loads(f"[{r}]") for r in rows])
    # exact: the same bits (round-trip digits), -0.0 included
    assert np.array_equal(back.view(np.uint64), x.view(np.uint64))
    # and valid CSV fields: no spaces, no quotes, six per row
    assert all(len(r.split(",")) == 6 and " " not in r and '"' not in r for r in rows)


def test_both_paths_give_the_same_numbers(monkeypatch):
    rng = np.random.default_rng(3)
    x = rng.normal(size=(50, 7)) * 10.0 ** rng.integers(-12, 12, size=(50, 7))
    fast = numtext.float_rows(x)
    monkeypatch.setattr(numtext, "_orjson", None)
    slow = numtext.float_rows(x)
    for a, b in zip(fast, slow):
        assert json.loads(f"[{a}]") == json.loads(f"[{b}]")


def test_shapes():
    assert numtext.float_rows(np.zeros((0, 6))) == []
    assert numtext.float_rows(np.zeros((3, 0))) == ["", "", ""]
    assert numtext.float_text([1.5, -2.0]) == "1.5,-2.0"
    with pytest.raises(ValueError):
        numtext.float_rows(np.zeros(3))


def test_batch_lines_equal_the_kernel(tmp_path):
    """results.jsonl and summary.csv of a vectorized study hold the kernel's doubles exactly."""
    from engsim.analysis import kernel
    from engsim.studies import batch
    from engsim.studies.design import read_study
    (tmp_path / "mc.toml").write_text('example = "v6-diesel"\n[monte_carlo]\nsamples = 300\nseed = 5\n'
                                      'rate_tolerance_percent = 20\n')
    study = read_study(tmp_path / "mc.toml")
    batch.run_batch(tmp_path / "out", studies=[study])
    sol = kernel.solve_batch(study.arrays)
    recs = [json.loads(line) for line in (tmp_path / "out" / "results.jsonl").read_text().splitlines()]
    assert len(recs) == 300
    freq = np.array([r["frequencies_hz"] for r in recs])
    static = np.array([r["static_cg"] for r in recs])
    assert np.array_equal(freq, sol.frequencies_hz)
    assert np.array_equal(static, sol.static[:, :6])
    lines = (tmp_path / "out" / "summary.csv").read_text().splitlines()
    head = lines[0].split(",")
    f1 = head.index("f1_hz")
    csv_freq = np.array([[float(v) for v in line.split(",")[f1:f1 + 6]] for line in lines[1:]])
    assert np.array_equal(csv_freq, sol.frequencies_hz)
