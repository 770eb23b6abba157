"""Subcommands of `balance` that judge the generated code: sil, simulate, figures, sweep, pil."""

from __future__ import annotations

import argparse


def register(sub: argparse._SubParsersAction, add) -> None:  # noqa: ANN001
    pass
