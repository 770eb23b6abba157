"""Studies on the closed loop: sweeps over robots (in processes or on a Dask cluster), the
margins of each [hardware] figure, the linear analysis, the noise study, the figures and
the export to python-control."""
