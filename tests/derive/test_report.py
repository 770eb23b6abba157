from derive.report import render


def test_terminal_output_is_not_wrapped_at_80_columns():
    """sympy's pretty-print wraps long expressions at 80 columns, which breaks them apart."""
    text = render("derived")
    assert "## mass matrix M(q)" in text and max(len(line) for line in text.splitlines()) > 80


def test_markdown_uses_display_math():
    text = render("derived", markdown=True)
    assert text.count("$$") >= 20 and "\\theta" in text
