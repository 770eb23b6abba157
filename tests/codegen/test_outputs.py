"""A generated folder is read through one class: its record, its Python module, its C."""

import pytest

from codegen.outputs import Generated
from derive.errors import UserError
from derive.params import load
from derive.record import ControllerRecord, RecordError

from ..conftest import PARAMS, REPO


def test_fresh_reads_the_parameter_file_once_and_gives_record_module_and_c(monkeypatch):
    from codegen import outputs

    calls = []
    monkeypatch.setattr(outputs, "load", lambda path: calls.append(path) or load(path))
    g = Generated.fresh(PARAMS[0], "ankle-assist")
    assert calls == [PARAMS[0]] and g.params == load(PARAMS[0])
    assert g.folder == REPO / "generated" / "ankle-assist" / PARAMS[0].stem
    assert g.record.design == "ankle-assist" and g.record.loop.kind == "ankle"
    assert g.record.bounds["tau"] > 0 and g.record.linear.column("tau").any()
    assert g.python_module().DESIGN == "ankle-assist"
    assert [p.name for p in g.c_sources] == ["balance.c", "balance.h", "balance_imu.c", "balance_imu.h"]


def test_the_record_round_trips_byte_for_byte():
    for design in ("paper", "corrected", "ankle-assist"):
        path = REPO / "generated" / design / "scenario1" / "design.json"
        record = ControllerRecord.from_json(path.read_text())
        assert record.to_json() == path.read_text()
        assert ControllerRecord.from_json(record.to_json()) == record


@pytest.mark.parametrize("text, says", [("{", "not JSON"), ('{"schema": 0}', "record schema 0"),
                                        ('{"schema": 1, "design": "x"}', "not a controller record")])
def test_a_bad_record_is_one_line(tmp_path, text, says):
    (tmp_path / "design.json").write_text(text)
    with pytest.raises(RecordError, match=says) as info:
        _ = Generated(tmp_path).record
    assert isinstance(info.value, UserError) and "\n" not in str(info.value)
