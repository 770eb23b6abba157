"""A stored record is stale exactly when its study would print other numbers."""

import json

import pytest

from balance.records import PROBES

from ..conftest import REPO


@pytest.mark.parametrize("record", sorted(PROBES))
def test_a_record_is_keyed_by_its_probes_numbers_not_by_files(record, monkeypatch):
    """The committed record matches its probe now, also with an edit the study does not run
    (here a link frame's description: the sources record runs the flight image over its UART,
    so an edit of the link's requests would be one the board and the host disagree on); a
    change to what it studies moves the probe: the default tilt noise for the noisy studies,
    the ankle's lag for the push bound (it has no noise)."""
    from balance.records import PUSH_RECORD
    from derive import contract, params

    stored = json.loads((REPO / record).read_text())["probe_sha256"]
    monkeypatch.setattr(contract, "LINK_FRAMES", tuple(
        (name, code, sender, f"{what} (edited)", fields)
        for name, code, sender, what, fields in contract.LINK_FRAMES))
    assert PROBES[record]() == stored
    if record == PUSH_RECORD:
        monkeypatch.setitem(params.SCHEMA, "hardware", {**params.SCHEMA["hardware"], "ankle_lag": 0.03})
    else:  # the tilt's noise in each IMU model: the white tilt's (the noise study), the MPU-6000's
        monkeypatch.setitem(params.SCHEMA, "hardware", {**params.SCHEMA["hardware"], "theta_noise": 2e-3})
        monkeypatch.setitem(params.SCHEMA, "imu", {**params.SCHEMA["imu"], "accel_noise_density": 800.0})
    assert PROBES[record]() != stored
