"""Subcommands of `balance` that generate files: generate, check, firmware."""

from __future__ import annotations

import argparse


def register(sub: argparse._SubParsersAction, add) -> None:  # noqa: ANN001
    pass
