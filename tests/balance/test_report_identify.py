"""The bench records of issue 22 are stale exactly when what their numbers depend on changes."""

import shutil

import pytest

from balance.report_identify import COVERAGE_RECORD, RECORD_INPUTS, SCALING_RECORD, inputs_hash

from ..conftest import REPO


@pytest.mark.parametrize("record, changed", [(COVERAGE_RECORD, "sim/identify.py"),
                                             (SCALING_RECORD, "sim/parallel.py")])
def test_a_record_goes_stale_with_its_inputs_and_only_with_them(record, changed, tmp_path):
    for rel in {*RECORD_INPUTS[record], "sim/figures.py"}:
        (tmp_path / rel).parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(REPO / rel, tmp_path / rel)
    before = inputs_hash(record, tmp_path)
    assert before == inputs_hash(record, REPO)
    (tmp_path / "sim" / "figures.py").write_text("# an unrelated module changed\n")
    assert inputs_hash(record, tmp_path) == before
    with (tmp_path / changed).open("a") as fh:
        fh.write("\n# changed\n")
    assert inputs_hash(record, tmp_path) != before


def test_a_hardware_default_is_an_input(monkeypatch):
    from derive import params

    before = inputs_hash(COVERAGE_RECORD)
    monkeypatch.setitem(params.SCHEMA["hardware"], "theta_noise", 2e-3)
    assert inputs_hash(COVERAGE_RECORD) != before
