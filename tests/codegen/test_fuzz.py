
import pytest

from codegen.outputs import record_of

from ..conftest import REPO
from .fuzz import fuzz

FOLDERS = ["paper/scenario1", "corrected/scenario1", "ankle-assist/scenario2"]


@pytest.mark.parametrize("folder", FOLDERS)
def test_sanitized_controller_survives_fuzzing(folder):
    """ASan + UBSan build; NaN, Inf, extreme and out-of-range inputs, mixed with motion."""
    generated = REPO / "generated" / folder
    y_eq = record_of(generated).y_eq
    assert fuzz(generated, y_eq, examples=60, seed=0) == 60


@pytest.mark.slow
def test_fuzzer_catches_a_missing_guard(tmp_path):
    """The harness can fail: with the input guard edited out, it reports the first bad step."""
    import shutil

    broken = tmp_path / "broken"
    shutil.copytree(REPO / "generated" / "paper" / "scenario1", broken)
    c = broken / "c" / "balance.c"
    source = c.read_text()
    assert "if (inputs_in_range(in)) {" in source
    unguarded = "if (inputs_in_range(in) || !inputs_finite(in)) {"
    c.write_text(source.replace("if (inputs_in_range(in)) {", unguarded))
    with pytest.raises(AssertionError, match="NaN/Inf input without its status bit"):
        fuzz(broken, 0.1, examples=200, seed=0)
