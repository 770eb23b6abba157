"""Identification: the log format, the experiment the controller carries out safely, the
fit of a log, its coverage study, and the retune from an identified robot."""
