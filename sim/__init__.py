"""The numeric simulator: judges the generated controllers on the paper and derived plants."""
