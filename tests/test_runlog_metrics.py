"""The run log and the metrics computed from it (no physics)."""

import json
import math

import numpy as np
import pytest

from ucat_twin.core.io import atomic_path, write_json
from ucat_twin.sim.metrics import compute_metrics, rms
from ucat_twin.sim.runlog import COLUMNS, RunLog

from conftest import scenario_stub


_scenario = scenario_stub


def _log(n=100, ex=0.1, ez=-0.05, epsi=0.0):
    log = RunLog(capacity=4)  # grows
    for k in range(n):
        t = 0.01 * k
        eta = np.array([1.0, 2.0, 0.3, 0.0, 0.0, math.pi - 0.01])
        eta_d = eta + np.array([ex, 0.0, ez, 0.0, 0.0, epsi])
        log.append(t=t, eta=eta, eta_d=eta_d, nu=np.zeros(6), tau=np.zeros(6), amplitude_cmd=np.zeros(4),
                   zero_direction_cmd=np.zeros(4), amplitude_real=np.zeros(4), zero_direction_real=np.zeros(4),
                   thrust=np.full(4, 1.5), force_alloc=np.zeros(4), fault=np.zeros(4), alloc_faulty=np.zeros(4),
                   saturated=float(k % 4 == 0), scale=1.0)
    return log


def test_rms_values():
    m = compute_metrics(_log(ex=0.1, ez=-0.05), _scenario())
    assert m["rms"]["x"] == pytest.approx(0.1)
    assert m["rms"]["y"] == pytest.approx(0.0)
    assert m["rms"]["z"] == pytest.approx(0.05)
    assert m["rms_position"] == pytest.approx(math.hypot(0.1, 0.05))
    assert m["saturation_fraction"] == pytest.approx(0.25)
    assert m["ticks"] == 100 and m["complete"] is True


def test_heading_error_is_wrapped():
    # reference 0.02 rad past +pi from the robot's heading: the error is 0.02, not 2 pi - 0.02
    m = compute_metrics(_log(epsi=0.02 - 2 * math.pi), _scenario())
    assert m["rms"]["psi"] == pytest.approx(0.02, abs=1e-12)


def test_rms_helper():
    assert rms([3.0, -3.0]) == 3.0
    assert math.isnan(rms([]))


def test_csv_round_trip_is_exact(tmp_path):
    log = _log(n=7)
    log.write_csv(tmp_path / "log.csv")
    back = RunLog.read_csv(tmp_path / "log.csv")
    assert back.data.shape == (7, len(COLUMNS))
    assert np.array_equal(back.data, log.data)
    assert (tmp_path / "log.csv").read_text().splitlines()[0] == ",".join(COLUMNS)


def test_atomic_write_keeps_old_file_on_failure(tmp_path):
    target = tmp_path / "metrics.json"
    write_json(target, {"a": 1})
    with pytest.raises(RuntimeError):
        with atomic_path(target) as tmp:
            tmp.write_text("{half")
            raise RuntimeError("interrupted")
    assert json.loads(target.read_text()) == {"a": 1}
    assert [p.name for p in tmp_path.iterdir()] == ["metrics.json"]


def _savetxt(log) -> str:
    import io

    buf = io.StringIO()
    np.savetxt(buf, log.data, delimiter=",", fmt="%.17g", header=",".join(COLUMNS), comments="")
    return buf.getvalue()


@pytest.mark.parametrize("n", [0, 1, 2, 37])
def test_csv_text_is_the_bytes_savetxt_writes(n, tmp_path):
    # constant columns are written as text once: -0.0, nan, inf, tiny and huge values among
    # them must come out as %.17g writes them; a column that varies in its last bit only is
    # not constant
    rng = np.random.default_rng(7)
    log = RunLog(capacity=max(n, 1))
    data = rng.standard_normal((n, len(COLUMNS))) * 10.0 ** rng.integers(-30, 30, size=len(COLUMNS))
    data[:, 1] = -0.0
    data[:, 2] = np.nan
    data[:, 3] = -np.inf
    data[:, 4] = 5e-324
    data[:, 5] = 1.0 / 3.0
    data[:, 6] = 0.1
    if n > 1:
        data[1, 6] = np.nextafter(0.1, 1.0)
        data[:, 7] = rng.integers(0, 2, size=n)
    log._data[:n] = data
    log.n = n
    text = log.to_csv_text()
    assert text == _savetxt(log)
    if n > 1:
        assert text.splitlines()[2].split(",")[1:8] == ["-0", "nan", "-inf", "4.9406564584124654e-324",
                                                         "0.33333333333333331", "0.10000000000000002",
                                                         "%.17g" % data[1, 7]]
    log.write_csv(tmp_path / "log.csv")
    assert np.array_equal(RunLog.read_csv(tmp_path / "log.csv").data, data, equal_nan=True)  # exact both ways
