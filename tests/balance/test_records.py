"""A stored record is stale exactly when its study would print other numbers."""

import json

import pytest

from balance.records import PROBES

from ..conftest import REPO


@pytest.mark.parametrize("record", sorted(PROBES))
def test_a_record_is_keyed_by_its_probes_numbers_not_by_files(record, monkeypatch):
    """The committed record matches its probe now, also with an edit the study does not run
    (here the link's requests); a change to what it simulates (the default tilt noise) moves
    the probe."""
    from derive import contract, params

    stored = json.loads((REPO / record).read_text())["probe_sha256"]
    monkeypatch.setattr(contract, "LINK_REQUEST", {**contract.LINK_REQUEST, "another": 9})
    assert PROBES[record]() == stored
    # the tilt's noise, in each IMU model: the white tilt's (the noise study) and the MPU-6000's
    monkeypatch.setitem(params.SCHEMA, "hardware", {**params.SCHEMA["hardware"], "theta_noise": 2e-3})
    monkeypatch.setitem(params.SCHEMA, "imu", {**params.SCHEMA["imu"], "accel_noise_density": 800.0})
    assert PROBES[record]() != stored
