"""Physics to symbolic expressions: the Euler-Lagrange model, the paper's equations,
the audit between them, and the controller design (Eq. 1-37)."""
