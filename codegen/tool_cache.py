"""A content-addressed store of what the external tools made (the cross compiler's images,
cppcheck's MISRA reports) and of the symbolic derivation's program files, so that the tests
and `balance report` do not build, analyse or derive the same bytes twice.

A key is the sha256 of everything the tool's output depends on: the input files' names and
bytes, the tool's version line, its flags and the code that drives it. Only a run that
succeeded is stored, and an entry appears whole or not at all (written beside, then renamed
into place); a process making an entry holds its key (`claimed`), so that another asking for
it meanwhile waits for it rather than making it too. The store lives in build/cache/ (`make
clean` empties it); BALANCE_TOOL_CACHE=off turns it off.
"""

from __future__ import annotations

import fcntl
import hashlib
import os
import shutil
import subprocess
import tempfile
from collections.abc import Iterable, Iterator
from contextlib import contextmanager
from functools import cache
from pathlib import Path

from codegen.paths import BUILD_DIR

CACHE_DIR = BUILD_DIR / "cache"


def enabled() -> bool:
    return os.environ.get("BALANCE_TOOL_CACHE", "on") != "off"


@cache
def version(executable: str) -> str:
    """The tool's first line of `--version` (part of every key)."""
    run = subprocess.run([executable, "--version"], capture_output=True, text=True)
    return (run.stdout.strip().splitlines() or [""])[0]


def key(kind: str, parts: Iterable[bytes]) -> str:
    digest = hashlib.sha256(kind.encode() + b"\0")
    for part in parts:
        digest.update(len(part).to_bytes(8, "little") + part)
    return digest.hexdigest()


def entry(kind: str, digest: str) -> Path | None:
    """The stored folder for `digest`, or None."""
    path = CACHE_DIR / kind / digest
    return path if enabled() and path.is_dir() else None


@contextmanager
def claimed(kind: str, digest: str) -> Iterator[Path | None]:
    """The stored folder for `digest`, or None with this process holding the key until the
    block ends (it runs the tool and stores): a second process that asks for the same key
    meanwhile waits for that entry instead of running the same tool on the same bytes beside
    it (the tests and `balance report --check` run at once)."""
    if not enabled():
        yield None
        return
    root = CACHE_DIR / kind
    root.mkdir(parents=True, exist_ok=True)
    with open(root / f".{digest}.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        yield entry(kind, digest)


def store(kind: str, digest: str, files: dict[str, Path]) -> None:
    """Keep copies of `files` (name -> path) under `digest`; a concurrent store of the same
    key wins or loses whole."""
    if not enabled():
        return
    root = CACHE_DIR / kind
    root.mkdir(parents=True, exist_ok=True)
    staging = Path(tempfile.mkdtemp(prefix=f".{digest[:12]}-", dir=root))
    for name, path in files.items():
        shutil.copyfile(path, staging / name)
    try:
        staging.rename(root / digest)
    except OSError:  # another process stored it first
        shutil.rmtree(staging, ignore_errors=True)
