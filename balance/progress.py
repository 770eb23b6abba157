"""Progress of long work, on stderr, only when stderr is a terminal (never in --json output)."""

from __future__ import annotations

import sys
from collections.abc import Callable


def progress_printer() -> Callable[[str], None]:
    if not sys.stderr.isatty():
        return lambda _msg: None
    return lambda msg: print(msg, file=sys.stderr, flush=True)
