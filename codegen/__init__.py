"""Symbolic expressions to files: CasADi kernels printed as C99 and Python by jinja2."""
