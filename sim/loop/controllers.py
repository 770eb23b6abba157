"""The generated controllers, loaded for the simulator: Python module or C through ctypes.

Both expose reset() and step(*INPUT_NAMES) -> OUTPUT_NAMES (derive/controller.py's contract).
"""

from __future__ import annotations

import ctypes
import hashlib
import os
import subprocess
from collections.abc import Callable
from pathlib import Path
from types import ModuleType

from codegen.outputs import Generated
from codegen.paths import BUILD_DIR
from derive.contract import INPUT_NAMES, OUTPUT_NAMES, OUTPUTS
from derive.errors import ToolFailure, require_tool

HOST_BUILD_DIR = BUILD_DIR / "host"  # host builds of the generated C, by content hash
HOST_CFLAGS = ["-std=c99", "-pedantic", "-Wall", "-Wextra", "-Werror", "-Wdouble-promotion",
               "-Wconversion", "-O2", "-fPIC", "-shared", "-ffp-contract=off"]


def load_python_module(generated: Path) -> ModuleType:
    return Generated(generated).python_module()


def python_controller(generated: Path, n: int | None = None):  # noqa: ANN201
    return load_python_module(generated).BalanceController(n)


def host_library(stem: str, c_files: list[Path], inputs: list[Path], flags: list[str],
                 includes: list[Path], compiler: Callable[[], str], out_dir: Path = HOST_BUILD_DIR
                 ) -> Path:
    """c_files compiled for the host into out_dir/lib<stem>-<hash>.so, once per content: the
    hash covers the flags and every input's name and bytes (not where the inputs lie), and
    the library is written beside and renamed into place. `compiler` is asked for only
    when there is something to build."""
    digest = hashlib.sha256("\0".join(flags).encode())
    for path in inputs:
        digest.update(path.name.encode() + b"\0" + path.read_bytes())
    lib = out_dir / f"lib{stem}-{digest.hexdigest()[:16]}.so"
    if not lib.exists():
        gcc = compiler()
        out_dir.mkdir(parents=True, exist_ok=True)
        tmp = lib.with_suffix(f".{os.getpid()}.tmp")
        run = subprocess.run([gcc, *flags, *(f"-I{d}" for d in includes), *map(str, c_files), "-o",
                              str(tmp), "-lm"], capture_output=True, text=True)
        if run.returncode != 0:
            first = (run.stderr.strip().splitlines() or ["no output"])[0]
            raise ToolFailure(f"{c_files[0]}: the host build failed: {first}")
        tmp.replace(lib)
    return lib


def build_shared(generated: Path, double: bool = False, out_dir: Path | None = None) -> Path:
    """Compile the generated C for the host, strictly, into a shared library."""
    c_dir = generated / "c"
    return host_library("balance", [c_dir / "balance.c"], [c_dir / "balance.c", c_dir / "balance.h"],
                        [*HOST_CFLAGS, *(["-DBALANCE_DOUBLE"] if double else [])], [c_dir],
                        lambda: require_tool("gcc", "gcc", "the simulator compiles the generated C "
                                             "for the host"), out_dir or HOST_BUILD_DIR)


def _state_struct(real: type, generated: Path) -> type:
    """balance_state_t: its fields, in order, are the generated module's STATE, then the
    live parameter table (balance_params_t: the module's PARAMS in order, then the values
    derived from them, DERIVED)."""
    module = load_python_module(generated)
    params = type("Params", (ctypes.Structure,),
                  {"_fields_": [(n, real) for n in (*module.PARAMS, *module.DERIVED)]})
    return type("State", (ctypes.Structure,),
                {"_fields_": [*((n, real) for n in module.STATE), ("params", params)]})


class CController:
    """The generated balance_step, called through ctypes."""

    def __init__(self, generated: Path, double: bool = False) -> None:
        real = ctypes.c_double if double else ctypes.c_float
        self.lib = ctypes.CDLL(str(build_shared(generated, double)))
        self.Input = type("Input", (ctypes.Structure,),
                          {"_fields_": [(name, real) for name in INPUT_NAMES]})
        self.Output = type("Output", (ctypes.Structure,), {"_fields_": [
            (name, real if kind == "real" else ctypes.c_uint32) for name, kind, *_ in OUTPUTS]})
        self.module = load_python_module(generated)
        self.State = _state_struct(real, generated)
        self.state = self.State()
        self._in, self._out = self.Input(), self.Output()
        self.lib.balance_init.argtypes = [ctypes.POINTER(self.State)]
        self.lib.balance_step.argtypes = [ctypes.POINTER(self.State), ctypes.POINTER(self.Input),
                                          ctypes.POINTER(self.Output)]
        self.reset()

    def reset(self) -> None:
        self.lib.balance_init(ctypes.byref(self.state))

    def state_values(self) -> dict[str, float]:
        return {name: getattr(self.state, name) for name, _ in self.State._fields_ if name != "params"}

    def set_param(self, name: str, value: float) -> bool:
        """balance_param_set on the parameter `name`; False (nothing changed) outside its bounds."""
        names = list(self.module.PARAMS)
        self.lib.balance_param_set.restype = ctypes.c_bool
        self.lib.balance_param_set.argtypes = [ctypes.c_void_p, ctypes.c_uint32,
                                               self.State._fields_[0][1]]
        return bool(self.lib.balance_param_set(ctypes.addressof(self.state.params),
                                               names.index(name), value))

    def step(self, *inputs: float) -> tuple:
        """balance_step on INPUT_NAMES; returns the fields of balance_output_t in order."""
        for name, value in zip(INPUT_NAMES, inputs, strict=True):
            setattr(self._in, name, value)
        self.lib.balance_step(ctypes.byref(self.state), ctypes.byref(self._in),
                              ctypes.byref(self._out))
        return tuple(getattr(self._out, name) for name in OUTPUT_NAMES)


def controller(kind: str, generated: Path, double: bool = False):  # noqa: ANN201
    if kind == "python":
        return python_controller(generated)
    if kind == "c":
        return CController(generated, double)
    raise ValueError(f"unknown controller {kind!r}")
