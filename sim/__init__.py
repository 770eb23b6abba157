"""The numeric simulator, which judges the generated controllers, in four wings:

- sim/loop/: the closed loop (plants, hardware, the controllers on the host, simulate, SIL);
- sim/study/: studies on the loop (sweeps, margins, the linear analysis, noise, figures,
  the export to python-control);
- sim/ident/: identification (the log, the experiment, the fit, its coverage, the retune);
- sim/board/: the board (PIL, HIL, the serial link's host end, telemetry, live parameters).

Imports flow loop -> study -> ident -> board (tests/test_layers.py)."""
