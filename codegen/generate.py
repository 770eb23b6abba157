"""Render the derived programs into <out>/program/ and one parameter file's controller into
<out>/<design>/<stem>/{c,python}/ and design.json, all or nothing.

Every file's banner names what produced it: the parameter file's hash and the producer
hash (codegen/provenance.py), over the design program's text, the templates and the code that
prints them, with comments and docstrings left out, so a file changes only when its
output does."""

from __future__ import annotations

import difflib
import os
import shutil
import subprocess
import tempfile
from collections.abc import Mapping
from dataclasses import dataclass
from functools import cache
from pathlib import Path
from types import ModuleType

import jinja2

from codegen import programs as program
from codegen.hoist import hoist
from codegen.imu import context as imu_printed
from codegen.kernels import block_function
from codegen.paths import GENERATED_DIR, REPO, folder  # noqa: F401 (gen.folder in the tests)
from codegen.printers import BOOL, C99, PYTHON, REAL, float32_text, print_function
from codegen.programs import design
from codegen.provenance import PROGRAM_DIR, TEMPLATES, check_owner, producer_hash, record
from derive.contract import (
    BLOCK_OUTPUTS,
    BOARD_STATUS,
    BUILD_ID_BYTES,
    FAULT,
    FLAGS,
    INPUT_NAMES,
    INPUTS,
    LINK_BAUD,
    LINK_FRAME_OVERHEAD,
    LINK_FRAMES,
    LINK_REQUEST,
    LINK_WAIT_TICKS,
    OUTPUTS,
    PARAM_RESULT,
    PRBS_TAPS,
    RESTART_ON_FAULT,
    STATUS,
    VALUE_OUTPUTS,
    input_limits,
    io_json,
    link_schema,
    link_type_size,
    safe_outputs,
)
from derive.controller import Block, blocks, initial_state, state_names, tunable_names, tunables
from derive.design import Design
from derive.designs import DESIGNS
from derive.errors import ToolFailure, UserError, require_tool
from derive.imu import (
    ACCEL_LSB_PER_G,
    BURST,
    BURST_BYTES,
    BURST_FIRST_REGISTER,
    GYRO_LSB_PER_DPS,
    Imu,
    filter_program,
)
from derive.params import Params, load
from derive.record import ControllerRecord
from derive.safety import OVERRUN_SHIFT, SUPERVISOR_STATUS, safety_constants

FILES = {"c/balance.h": "balance.h.jinja", "c/balance.c": "balance.c.jinja",
         "python/balance_controller.py": "balance_controller.py.jinja",
         "c/balance_imu.h": "balance_imu.h.jinja", "c/balance_imu.c": "balance_imu.c.jinja",
         "python/balance_imu.py": "balance_imu.py.jinja"}
# The link's frames are the same for every design and parameter file: written once, into
# <out>/link/, beside program/.
LINK_DIR = "link"
LINK_FILES = {"balance_link.h": "balance_link.h.jinja", "balance_link.c": "balance_link.c.jinja"}


@dataclass(frozen=True)
class PrintedBlock:
    equation: str
    title: str
    operations: int
    c: list[str]
    python: list[str]
    kinds: dict[str, str]  # output -> REAL or BOOL
    functions: frozenset[str]
    inputs: tuple[str, ...]


@cache
def environment(templates: Path = TEMPLATES) -> jinja2.Environment:
    """Values reach the templates as Python literals; `c` prints one as a C real (both builds)
    and `f32` as a float32 literal."""
    env = jinja2.Environment(loader=jinja2.FileSystemLoader(str(templates)),
                             undefined=jinja2.StrictUndefined, keep_trailing_newline=True,
                             autoescape=False)
    env.filters["c"] = lambda text: C99.literal(float(text))
    env.filters["f32"] = lambda text: float32_text(float(text)) + "f"
    return env


def _needed_outputs(all_blocks: list[Block], state: tuple[str, ...]) -> list[list[str]]:
    needed: set[str] = set(BLOCK_OUTPUTS) | {f"{name}_next" for name in state}
    per_block: list[list[str]] = []
    for block in reversed(all_blocks):
        per_block.append([name for name in block.outputs if name in needed])
        needed |= set(block.inputs)
    return list(reversed(per_block))


def print_blocks(all_blocks: list[Block], state: tuple[str, ...]) -> list[PrintedBlock]:
    """Each block in both languages; a block's boolean outputs are boolean inputs downstream."""
    printed = []
    kinds = dict.fromkeys(FLAGS, BOOL)
    for block, outputs in zip(all_blocks, _needed_outputs(all_blocks, state), strict=True):
        fn = block_function(block, outputs)
        ins = list(block.inputs)
        c = print_function(fn, C99, ins, outputs, kinds)
        py = print_function(fn, PYTHON, ins, outputs, kinds)
        out_kinds = dict(zip(outputs, c.output_kinds, strict=True))
        kinds |= out_kinds
        printed.append(PrintedBlock(block.equation, block.title, c.operations, c.statements,
                                    py.statements, out_kinds, c.functions, block.inputs))
    return printed


def print_derived(derived: Block) -> PrintedBlock | None:
    """The live table's derived values (codegen/hoist.py) in both languages; None when the
    step reads no expression of the table."""
    if not derived.assignments:
        return None
    fn = block_function(derived)
    ins, outs = list(derived.inputs), list(derived.outputs)
    c, py = (print_function(fn, lang, ins, outs, prefix="t") for lang in (C99, PYTHON))
    return PrintedBlock(derived.equation, derived.title, c.operations, c.statements, py.statements,
                        dict.fromkeys(outs, REAL), c.functions, derived.inputs)


def _literal(x: float) -> str:
    return repr(float(x))


def io_context(y_eq: float, p: Params) -> dict[str, object]:
    """The I/O contract and the fault rules of derive/contract.py, as the templates need them."""
    safe = safe_outputs(y_eq)
    limits = input_limits(p.y_min, p.y_max)
    return {
        "inputs": [{"name": n, "unit": u, "what": w, "lo": _literal(limits[n][0]),
                    "hi": _literal(limits[n][1]), "symmetric": limits[n][0] == -limits[n][1]}
                   for n, u, w in INPUTS],
        "outputs": [{"name": n, "real": k == "real", "unit": u, "what": w,
                     "safe": _literal(safe[n]) if n in safe else None} for n, k, u, w in OUTPUTS],
        "faults": {name: {"what": f.when, "initial": f.state == "initial"} for name, f in FAULT.items()},
        "input_faults": [{"status": f.status, "passes": f.passes} for f in FAULT.values()
                         if f.state == "restart"],  # in precedence order (derive/contract.py)
        "value_outputs": list(VALUE_OUTPUTS),
        "status": [{"name": n, "hex": f"0x{v:02X}", "flag": flag, "what": w}
                   for n, v, flag, w in STATUS],
    }


SAFETY_UNITS = {"rad": "rad", "m": "m", "nm": "N m", "samples": "samples", "ms": "ms"}


def safety_context(safety: Mapping[str, float | int]) -> dict[str, object]:
    """derive/safety.py's fall and arming criteria (the record's) and the supervisor's status
    bits, as balance.h defines them for the firmware."""
    defines = []
    for key, value in safety.items():
        unit = SAFETY_UNITS[key.rsplit("_", 1)[1]]
        text = f"{value}u" if isinstance(value, int) else float32_text(float(value)) + "f"
        defines.append({"name": key.upper(), "text": text, "unit": unit})
    return {"safety": defines,
            "supervisor_status": [{"name": n, "hex": f"0x{v:05X}", "what": w}
                                  for n, v, w in SUPERVISOR_STATUS],
            "overrun_shift": OVERRUN_SHIFT}


def controller_record(d: Design, printed: list[PrintedBlock], producer: str) -> ControllerRecord:
    """design.json: the design's parts, the I/O contract, the supervisor's constants, the
    live parameters, the operation count and the provenance."""
    p = d.params
    return ControllerRecord(**d.record_parts(), io=io_json(), safety=safety_constants(p),
                            tunables=tuple({"index": i, **t.__dict__}
                                           for i, t in enumerate(tunables(d))),
                            operations_per_step=sum(b.operations for b in printed),
                            provenance=record(p, producer))


def context(rec: ControllerRecord, printed: list[PrintedBlock], derived: PrintedBlock | None,
            state: tuple[str, ...], initial: dict[str, float], p: Params) -> dict[str, object]:
    """The templates' values: the record's, the printed blocks, the live table's derived
    values and the state they update."""
    banner = (f"Generated by `balance generate` from {rec.params} "
              f"(sha256 {p.sha256[:16]}), producer {rec.provenance['producer'][:16]}, design "
              f"{rec.design} (model {rec.model}). DO NOT EDIT: change the parameter file or "
              f"derive/ and regenerate.")
    kinds = {name: kind for block in printed for name, kind in block.kinds.items()}
    return {
        "banner": banner, "operations": rec.operations_per_step, "params_name": rec.params,
        "design": rec.design, "state": list(state), **io_context(rec.y_eq, p),
        "state_read": [n for n in state if any(n in block.inputs for block in printed)],
        "inputs_read": [n for n in INPUT_NAMES if any(n in block.inputs for block in printed)],
        "real_locals": sorted(n for n, k in kinds.items() if k == REAL),
        "bool_locals": sorted(n for n, k in kinds.items() if k == BOOL),
        "functions": sorted(set().union(*(block.functions for block in printed))),
        "blocks": printed, "tau_max": _literal(rec.bounds["tau"]), "derived": derived,
        "params_read": [n for n in [t["name"] for t in rec.tunables] + list(derived.kinds if derived else ())
                        if any(n in block.inputs for block in printed)],
        "servo": _servo(p), **imu_context(p),
        "initial": [(k, _literal(v)) for k, v in initial.items()],
        "restart_on_fault": [(k, _literal(v)) for k, v in RESTART_ON_FAULT.items()],
        "Ts": _literal(rec.Ts), "y_eq": _literal(rec.y_eq), "y_min": _literal(p.y_min),
        "y_max": _literal(p.y_max), "F_max": _literal(rec.bounds["u_c"]),
        "control_hz": round(1.0 / rec.Ts), **safety_context(rec.safety), "link": link_context(),
        "tunables": [{**t, "default_literal": _literal(t["default"]), "lo_literal": _literal(t["lo"]),
                      "hi_literal": _literal(t["hi"])} for t in rec.tunables],
    }


def imu_context(p: Params) -> dict[str, object]:
    """The board's tilt filter for this file's [imu] (derive/imu.py) and the MPU-6000
    registers it assumes."""
    model = Imu.of(p.imu(), p.g)
    return {"imu": imu_printed(filter_program(model, p.Ts)), "imu_table": p.imu(),
            "imu_burst": {"bytes": BURST_BYTES, "first": BURST_FIRST_REGISTER, "names": list(BURST)},
            "imu_registers": {"config": p.imu_dlpf,
                              "gyro": list(GYRO_LSB_PER_DPS).index(p.imu_gyro_full_scale) << 3,
                              "accel": list(ACCEL_LSB_PER_G).index(p.imu_accel_full_scale) << 3,
                              "gyro_lsb": _literal(model.gyro_lsb)}}


def _servo(p: Params) -> dict[str, str] | None:
    """The ankle's position servo ([hardware] ankle_interface = "position"), or None."""
    if p.ankle_interface != "position":
        return None
    return {"stiffness": _literal(p.servo_stiffness), "stall": _literal(p.servo_stall_torque),
            "resolution": _literal(p.servo_resolution)}


_C_TYPES = {"f32": "float", "u32": "uint32_t", "u16": "uint16_t", "u8": "uint8_t"}


def link_context() -> dict[str, object]:
    """derive/contract.py's link table as balance_link.{h,c} print it: offsets and C types."""
    frames = []
    for name, code, sender, what, fields in LINK_FRAMES:
        offset, rows = 0, []
        for field, kind in fields:
            size = link_type_size(kind)
            base = "u8" if kind.startswith("u8[") else kind
            rows.append({"name": field, "kind": base, "ctype": _C_TYPES[base], "offset": offset,
                         "size": size, "array": f"[{size}]" if base != kind else ""})
            offset += size
        frames.append({"name": name, "code": code, "sender": sender, "what": what, "fields": rows,
                       "receiver": "host" if sender == "board" else "board", "size": offset})
    largest = max(f["size"] for f in frames) + LINK_FRAME_OVERHEAD
    return {"schema": link_schema(), "baud": LINK_BAUD, "wait_ticks": LINK_WAIT_TICKS,
            "overhead": LINK_FRAME_OVERHEAD, "max_payload": largest - LINK_FRAME_OVERHEAD,
            "max_encoded": largest + largest // 254 + 2, "build_id_bytes": BUILD_ID_BYTES,
            "requests": list(LINK_REQUEST.items()), "board_status": list(BOARD_STATUS),
            "param_results": list(PARAM_RESULT.items()),
            "prbs_taps": sorted(PRBS_TAPS.items()), "frames": frames}


@dataclass(frozen=True)
class Programs:
    """The derived programs (codegen/programs.py): their text and their modules."""

    sources: dict[str, str]
    modules: dict[str, ModuleType]

    @classmethod
    def derive(cls) -> Programs:
        """Fresh from the symbolic derivation (what `balance generate` and `check` use; one
        derivation per tree, codegen/programs.py derived_sources)."""
        sources = program.derived_sources()
        modules = {Path(rel).stem: program.execute(text, Path(rel).stem)
                   for rel, text in sources.items() if program.is_module(rel)}
        return cls(sources, modules)

    @classmethod
    def committed(cls) -> Programs:
        """The committed generated/program/: any other parameter file needs no sympy."""
        folder = GENERATED_DIR / PROGRAM_DIR
        sources = {path.name: path.read_text() for path in sorted(folder.iterdir())
                   if path.suffix in program.SUFFIXES}
        modules = {Path(rel).stem: program.committed(Path(rel).stem)
                   for rel in sources if program.is_module(rel)}
        return cls(sources, modules)


def render_link() -> dict[str, str]:
    """generated/link/: the link's payloads (derive/contract.py LINK_FRAMES)."""
    ctx = {"link": link_context(),
           "banner": f"Generated by `balance generate` from derive/contract.py LINK_FRAMES (schema "
                     f"0x{link_schema():08X}). DO NOT EDIT: change the contract and regenerate."}
    env = environment()
    return {rel: env.get_template(tpl).render(**ctx) for rel, tpl in LINK_FILES.items()}


def render(p: Params, design_name: str, programs: Programs) -> dict[str, str]:
    """Every generated file of one parameter file and design, relative path -> text."""
    d = design(p, design_name, programs.modules)
    producer = producer_hash(programs.sources[f"{d.spec.module}.py"])
    state = state_names(d)
    hoisted = hoist(blocks(d), tunable_names(d))
    printed = print_blocks(hoisted.blocks, state)
    rec = controller_record(d, printed, producer)
    ctx = context(rec, printed, print_derived(hoisted.derived), state, initial_state(d), p)
    env = environment()
    files = {rel: env.get_template(tpl).render(**ctx) for rel, tpl in FILES.items()}
    files["design.json"] = rec.to_json()
    return files


def write_tree(root: Path, files: dict[str, str]) -> None:
    for rel, text in sorted(files.items()):
        path = root / rel
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text)


def generate(param_files: list[str | Path], out: str | Path, designs: tuple[str, ...] = DESIGNS,
             derive: bool = False, compile_c: bool = True) -> list[Path]:
    """Render everything first; replace the output folders only when every stage succeeded."""
    return generate_params([load(path) for path in param_files], Path(out), designs, derive,
                           compile_c)


def generate_params(loaded: list[Params], out: Path, designs: tuple[str, ...] = DESIGNS,
                    derive: bool = False, compile_c: bool = True) -> list[Path]:
    """generate() for parameters already loaded (and possibly changed with Params.replace).
    With `derive`, the programs come fresh from the symbolic derivation (balance generate,
    balance check); otherwise from the committed generated/program/. Either way they are
    written with the controllers. Without `compile_c` the C is not compiled (`balance check`:
    text equal to the committed, which compiled when it was generated, compiles too)."""
    if compile_c:
        host_compiler()  # before any work: generation compiles the C before it writes anything
    for p in loaded:
        for name in designs:
            check_owner(out / folder(p.stem, name), p)
    try:  # before any symbolic work: an output folder that cannot be written is refused at once
        out.mkdir(parents=True, exist_ok=True)
        staging = Path(tempfile.mkdtemp(prefix=".staging-", dir=out))
    except OSError as exc:
        raise UserError(f"{out}: cannot write there ({exc.strerror})") from None
    try:
        programs = Programs.derive() if derive else Programs.committed()
        rendered = {folder(p.stem, name): render(p, name, programs) for p in loaded
                    for name in designs}
        write_tree(staging / "new" / PROGRAM_DIR, programs.sources)
        write_tree(staging / "new" / LINK_DIR, render_link())
        for rel, files in rendered.items():
            write_tree(staging / "new" / rel, files)
        if compile_c:
            compile_check(*(staging / "new" / rel / "c" for rel in rendered))
            compile_check(staging / "new" / LINK_DIR, source="balance_link.c")
            for plant_c in program.plant_c_sources():
                compile_check(staging / "new" / PROGRAM_DIR, source=plant_c)
        _swap_in(staging, out, [Path(PROGRAM_DIR), Path(LINK_DIR), *rendered])
    finally:
        shutil.rmtree(staging, ignore_errors=True)
    return [out / rel for rel in rendered]


STRICT_CFLAGS = ["-std=c99", "-pedantic", "-Wall", "-Wextra", "-Werror", "-Wdouble-promotion",
                 "-Wconversion", "-Wshadow"]


class CompileError(ToolFailure):
    """The generated C does not compile strictly: nothing is written."""


def host_compiler() -> str:
    return require_tool("gcc", "gcc", "generation compiles the C before it writes anything")


def compile_check(*c_dirs: Path, source: str = "balance.c") -> None:
    """The generation stage that proves the C compiles strictly (float and double builds),
    every folder's two builds at once."""
    gcc = host_compiler()
    runs = [(c_dir / source, subprocess.Popen([gcc, *STRICT_CFLAGS, *extra, "-fsyntax-only",
                                               str(c_dir / source)],
                                              stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                                              text=True))
            for c_dir in c_dirs for extra in ([], ["-DBALANCE_DOUBLE"])]
    failed = None
    for source, run in runs:
        _, stderr = run.communicate()
        if run.returncode != 0 and failed is None:
            lines = stderr.strip().splitlines() or ["?"]
            first = next((line for line in lines if "error" in line), lines[0])
            failed = f"{source}: does not compile: {first}"
    if failed:
        raise CompileError(failed)


def _swap_in(staging: Path, out: Path, folders: list[Path]) -> None:
    for index, rel in enumerate(folders):
        target, old = out / rel, staging / f"old-{index}"
        target.parent.mkdir(parents=True, exist_ok=True)
        if target.exists():
            os.replace(target, old)
        os.replace(staging / "new" / rel, target)


def tree_text(root: Path) -> dict[str, str]:
    return {str(p.relative_to(root)): p.read_text() for p in sorted(root.rglob("*"))
            if p.is_file() and "__pycache__" not in p.parts}


def drift(param_files: list[Path], committed: Path, designs: tuple[str, ...] = DESIGNS) -> str:
    """Regenerate into a temporary folder; the unified diff against `committed` ('' if equal)."""
    fresh: dict[str, str] = {}
    old: dict[str, str] = {}
    with tempfile.TemporaryDirectory(prefix="balance-check-") as tmp:
        for out in [Path(tmp) / PROGRAM_DIR, Path(tmp) / LINK_DIR,
                    *generate(param_files, Path(tmp), designs, derive=True, compile_c=False)]:
            rel = out.relative_to(tmp)
            fresh |= {str(rel / k): v for k, v in tree_text(out).items()}
            if (committed / rel).exists():
                old |= {str(rel / k): v for k, v in tree_text(committed / rel).items()}
    return tree_diff(old, fresh)


def tree_diff(old: dict[str, str], fresh: dict[str, str]) -> str:
    """The unified diff of two trees of text, file by file ('' if equal); a file missing from
    one side is empty there."""
    diff: list[str] = []
    for rel in sorted(set(old) | set(fresh)):
        diff += difflib.unified_diff(old.get(rel, "").splitlines(True),
                                     fresh.get(rel, "").splitlines(True),
                                     f"committed/{rel}", f"regenerated/{rel}")
    return "".join(diff)
