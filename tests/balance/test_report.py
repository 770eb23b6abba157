"""The report's plumbing (the content is checked by `balance report --check` in make test)."""

from balance import report

from ..conftest import REPO


def test_every_readme_marker_is_a_table_the_report_writes():
    names = {m.group("name") for m in report.MARKER.finditer((REPO / "README.md").read_text())}
    assert names and names <= set(report.TITLES)


def test_markers_are_filled_and_kept():
    tables = {name: f"TABLE {name}\n" for name in report.TITLES}
    text = report.readme_with(tables)
    for name in {m.group("name") for m in report.MARKER.finditer(text)}:
        assert f"<!-- report:{name} -->\nTABLE {name}\n<!-- /report:{name} -->" in text
    assert report.readme_with(tables) == report.MARKER.sub(lambda m: m.group(0), text)


def test_numbers_print_at_a_fixed_precision():
    assert report._fmt(0.123456) == "0.123" and report._fmt([1583.07, 331.5]) == "[1583, 332]"
    assert report._fmt(None) == "-" and report._fmt(True) == "yes" and report._fmt(7) == "7"
