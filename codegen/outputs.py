"""A parameter file's generated controller: generated/<design>/<stem>/, checked fresh, and
read through one class.

Light to import (no sympy, no CasADi). Every command that uses a generated controller
finds it here; a folder that was never generated, or was generated from another version of
the file or of the derivation program, templates and printer, is refused with one line
naming the command that fixes it (codegen/provenance.py). Nothing is generated on demand.
"""

from __future__ import annotations

import hashlib
import importlib.util
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path
from types import ModuleType

from codegen.paths import GENERATED_DIR
from codegen.provenance import fresh_folder, repo_relative
from derive.params import Params, load
from derive.record import ControllerRecord, RecordError

RECORD_FILE = "design.json"
PYTHON_FILE = "python/balance_controller.py"
IMU_FILE = "python/balance_imu.py"  # the board's tilt filter
C_DIR = "c"


def generated_folder(params: str | Path, design: str, root: str | Path = GENERATED_DIR) -> Path:
    """The controller `balance generate --params params --design design` wrote, if still fresh."""
    return fresh_folder(Path(params), design, Path(root))


@dataclass(frozen=True)
class Generated:
    """One generated folder: its record (design.json), its Python controller and its C."""

    folder: Path
    params: Params | None = None  # the parameter file it was checked fresh against

    def __post_init__(self) -> None:
        object.__setattr__(self, "folder", Path(self.folder))

    @classmethod
    def fresh(cls, params: str | Path, design: str, root: str | Path = GENERATED_DIR) -> Generated:
        """The folder of `params` and `design`, checked fresh; the file is read once."""
        p = load(params)
        return cls(fresh_folder(Path(params), design, Path(root), loaded=p), p)

    @cached_property
    def record(self) -> ControllerRecord:
        path = self.folder / RECORD_FILE
        try:
            text = path.read_text()
        except OSError as exc:
            raise RecordError(f"{repo_relative(path)}: unreadable ({exc.strerror})") from None
        return ControllerRecord.from_json(text, repo_relative(path))

    @property
    def c_dir(self) -> Path:
        return self.folder / C_DIR

    @property
    def c_sources(self) -> list[Path]:
        return sorted(self.c_dir.glob("*"))

    def python_module(self) -> ModuleType:
        """python/balance_controller.py, loaded under a name of its own path."""
        return _load(self.folder / PYTHON_FILE)

    def imu_module(self) -> ModuleType:
        """python/balance_imu.py: the board's tilt filter, as the firmware runs it."""
        return _load(self.folder / IMU_FILE)


def _load(path: Path) -> ModuleType:
    name = f"{path.stem}_{hashlib.sha256(str(path).encode()).hexdigest()[:12]}"
    spec = importlib.util.spec_from_file_location(name, path)
    if spec is None or spec.loader is None:
        raise FileNotFoundError(path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def record_of(folder: str | Path) -> ControllerRecord:
    return Generated(folder).record
