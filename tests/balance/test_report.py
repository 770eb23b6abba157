"""The report's plumbing (the content is checked by `balance report --check` in make test)."""

from balance import report

from ..conftest import REPO


def test_every_marker_is_a_table_the_report_writes():
    names = {m.group("name") for rel in report.MARKED
             for m in report.MARKER.finditer((REPO / rel).read_text())}
    assert names and names <= set(report.TITLES)


def test_markers_are_filled_and_kept():
    tables = {name: f"TABLE {name}\n" for name in report.TITLES}
    text = report.with_tables(report.GUIDE, tables)
    for name in {m.group("name") for m in report.MARKER.finditer(text)}:
        assert f"<!-- report:{name} -->\nTABLE {name}\n<!-- /report:{name} -->" in text
    assert report.with_tables(report.GUIDE, tables) == report.MARKER.sub(lambda m: m.group(0), text)


def test_the_readme_is_one_a_newcomer_reads_to_the_end():
    """What it is, what it needs, the two commands, the robot path, the designs and where
    the results live, in at most about 300 lines (the tables are in docs/)."""
    text = (REPO / "README.md").read_text()
    assert len(text.splitlines()) <= 300
    for heading in ("## What you need", "## The two commands", "## Put it on your robot",
                    "## The designs", "## Where the results live"):
        assert heading in text
    assert "../shared" not in text and "Tran" in text


def test_numbers_print_at_a_fixed_precision():
    assert report._fmt(0.123456) == "0.123" and report._fmt([1583.07, 331.5]) == "[1583, 332]"
    assert report._fmt(None) == "-" and report._fmt(True) == "yes" and report._fmt(7) == "7"


def test_a_linked_figure_that_is_missing_or_redrawn_differently_fails_the_check(tmp_path, monkeypatch):
    from balance import report

    fresh = tmp_path / "fresh"
    fresh.mkdir()
    (fresh / "same.png").write_bytes(b"drawn")
    (fresh / "changed.png").write_bytes(b"drawn now")
    monkeypatch.setattr(report, "figures", lambda progress, docs, out: sorted(fresh.iterdir()))
    committed = report.REPO / "build" / "report-figures-test"
    committed.mkdir(parents=True, exist_ok=True)
    (committed / "same.png").write_bytes(b"drawn")
    (committed / "changed.png").write_bytes(b"drawn before")
    text = "".join(f"![x](build/report-figures-test/{name}.png)\n" for name in ("same", "changed", "gone"))
    problems = report.check_figures({"README.md": text}, lambda _: None)
    assert problems == ["build/report-figures-test/changed.png: differs from what balance report draws now",
                        "build/report-figures-test/gone.png: linked but missing"]


def test_every_table_comes_from_a_declared_section_over_registered_designs():
    """The sections declare their tables, commands and designs (from the registry); the
    noise table is built from its record. No design is named in the report's code."""
    import ast

    from derive.designs import DESIGNS
    from derive.program import MODELS

    declared = {t for section in report.SECTIONS for t in section.tables}
    assert set(report.ORDER) - declared == {"noise"}
    for section in report.SECTIONS:
        assert section.commands and set(section.designs) <= set(DESIGNS)
    names = set(DESIGNS) - set(MODELS)  # "paper" is a plant model's name too
    for path in sorted((REPO / "balance" / "report").glob("*.py")):
        constants = {n.value for n in ast.walk(ast.parse(path.read_text()))
                     if isinstance(n, ast.Constant) and isinstance(n.value, str)}
        assert not constants & names, f"{path.name} names {sorted(constants & names)}"


def test_a_goal_is_met_only_by_a_measured_value_inside_it():
    """balance/report/goals.py: a fall or an unstable loop misses its goal, a value is judged
    against the issue's bound, and the published design against its own instruction budget."""
    from balance.report.format import PUBLISHED
    from balance.report.goals import GOALS, PUBLISHED_INSTRUCTIONS, _cell, _met

    assert not _met("gyro-lqg", "tau_rms", None) and _cell("gyro-lqg", "disk", None) == "**unstable**"
    assert _met("gyro-lqg", "tau_rms", 0.05) and not _met("gyro-lqg", "tau_rms", 0.0501)
    assert _met("gyro-lqg", "disk", (6.0, 35.0)) and not _met("gyro-lqg", "disk", (6.2, 34.9))
    assert _met("gyro-lqg", "push", (1.3, 1.4)) and not _met("gyro-lqg", "push", (1.3, 1.29))
    assert _met("gyro-lqg", "instructions", 419) and not _met(PUBLISHED, "instructions", 177)
    assert _met(PUBLISHED, "instructions", PUBLISHED_INSTRUCTIONS)
    assert _cell("gyro-lqg", "sign_changes", (40.2, 54.4)) == "**40.2 (54.4)** (missed)"
    assert set(GOALS) == {"tau_rms", "u_c_rms", "sign_changes", "disk", "disk_friction",
                          "delay_linear", "delay_simulated", "slowest", "recoverable", "mass",
                          "push", "instructions"}
