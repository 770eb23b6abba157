"""codegen/tool_cache.py: the same bytes through the same tool give the stored output; any
byte changed, or the store turned off, runs the tool again."""

import pytest

from codegen import misra, tool_cache
from codegen.firmware import build

from ..conftest import REPO

pytestmark = pytest.mark.toolchain
C_DIR = REPO / "generated" / "ankle-assist" / "scenario1" / "c"


@pytest.fixture
def store(tmp_path, monkeypatch):
    monkeypatch.setattr(tool_cache, "CACHE_DIR", tmp_path / "cache")
    return tmp_path / "cache"


def _calls(monkeypatch, module, name: str) -> list:
    calls = []
    real = getattr(module, name)
    monkeypatch.setattr(module, name, lambda *a, **k: calls.append(a) or real(*a, **k))
    return calls


def test_a_second_build_of_the_same_bytes_comes_from_the_store(store, tmp_path, monkeypatch):
    from codegen import firmware

    generated = C_DIR.parent
    first = build(generated, tmp_path / "one", "pil", "cortex-m4f")
    compiles = _calls(monkeypatch, firmware, "_run")
    second = build(generated, tmp_path / "two", "pil", "cortex-m4f")
    assert not any("-c" in call[0] for call in compiles)  # no compiler run, only `size`
    assert second.bin.read_bytes() == first.bin.read_bytes()
    assert (second.text, second.data, second.bss) == (first.text, first.data, first.bss)
    assert all(path.exists() for path in second.objects.values())
    monkeypatch.setenv("BALANCE_TOOL_CACHE", "off")
    build(generated, tmp_path / "three", "pil", "cortex-m4f")
    assert any("-c" in call[0] for call in compiles)


def test_a_changed_byte_is_analysed_afresh(store, tmp_path, monkeypatch):
    runs = _calls(monkeypatch, misra, "_run_cppcheck")
    first = misra.violations(C_DIR)
    assert misra.violations(C_DIR) == first and len(runs) == 1
    for name in ("balance.c", "balance.h"):
        (tmp_path / name).write_bytes((C_DIR / name).read_bytes())
    with (tmp_path / "balance.c").open("a") as f:  # a required rule broken (15.6)
        f.write("int balance_extra(int x);\nint balance_extra(int x)\n{\n    if (x > 1) x = 2;\n"
                "    return x;\n}\n")
    assert "15.6" in misra.required(misra.violations(tmp_path)) and len(runs) == 2


def test_a_store_is_whole_or_absent(store, tmp_path):
    (tmp_path / "a").write_text("one")
    tool_cache.store("kind", "k1", {"a": tmp_path / "a"})
    (tmp_path / "a").write_text("two")
    tool_cache.store("kind", "k1", {"a": tmp_path / "a"})  # the first store stays
    assert (tool_cache.entry("kind", "k1") / "a").read_text() == "one"
    assert [p.name for p in (store / "kind").iterdir()] == ["k1"]
    assert tool_cache.entry("kind", "k2") is None


def test_a_derivation_is_kept_and_a_changed_byte_in_derive_derives_afresh(store, tmp_path,
                                                                          monkeypatch):
    import shutil

    from codegen import programs

    derivations = _calls(monkeypatch, programs, "sources")
    first = programs.derived_sources()
    second = programs.derived_sources()
    assert len(derivations) == 1 and second == first
    assert first == {p.name: p.read_text() for p in (REPO / "generated" / "program").iterdir()
                     if p.suffix in programs.SUFFIXES}
    copy = tmp_path / "tree"
    shutil.copytree(REPO / "derive", copy / "derive", ignore=shutil.ignore_patterns("__pycache__"))
    (copy / "codegen").mkdir()
    shutil.copy(REPO / "codegen" / "programs.py", copy / "codegen")
    assert programs.derivation_key(copy) == programs.derivation_key(REPO)
    design = copy / "derive" / "design.py"
    design.write_text(design.read_text() + "\n")
    assert programs.derivation_key(copy) != programs.derivation_key(REPO)
    before = programs.derivation_key(REPO)
    monkeypatch.setenv("PYTHONHASHSEED", "12345")
    assert programs.derivation_key(REPO) != before


def test_a_second_claim_of_a_key_waits_for_the_first_and_takes_its_entry(store, tmp_path):
    import threading
    import time

    seen = []

    def first() -> None:
        with tool_cache.claimed("k", "d") as stored:
            seen.append(stored)
            time.sleep(0.3)  # the tool running
            made = tmp_path / "out"
            made.write_text("made once")
            tool_cache.store("k", "d", {"out": made})

    worker = threading.Thread(target=first)
    worker.start()
    while not seen:
        time.sleep(0.01)
    with tool_cache.claimed("k", "d") as stored:
        seen.append(stored)
    worker.join()
    assert seen[0] is None and (seen[1] / "out").read_text() == "made once"
