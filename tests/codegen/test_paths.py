"""Where outputs go, and that each is written whole or not at all."""

import pytest

from codegen.paths import whole


def test_a_file_is_replaced_whole_and_no_part_is_left(tmp_path):
    path = tmp_path / "figures" / "run.png"
    whole(path, lambda part: part.write_bytes(b"first"))
    whole(path, lambda part: part.write_bytes(b"second"))
    assert path.read_bytes() == b"second"
    assert [p.name for p in path.parent.iterdir()] == ["run.png"]


def test_a_write_that_fails_leaves_the_old_file_and_no_part(tmp_path):
    path = tmp_path / "results.md"
    path.write_text("the old tables")

    def half(part):
        part.write_text("half of the new")
        raise KeyboardInterrupt  # a user's Ctrl-C mid-write

    with pytest.raises(KeyboardInterrupt):
        whole(path, half)
    assert path.read_text() == "the old tables"
    assert [p.name for p in tmp_path.iterdir()] == ["results.md"]


def test_the_part_keeps_the_suffix_a_writer_reads_its_format_from(tmp_path):
    seen = []
    whole(tmp_path / "run.gif", lambda part: (seen.append(part.suffix), part.write_bytes(b"")))
    assert seen == [".gif"]
