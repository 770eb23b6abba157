"""What a generated controller was made from, and the check that it still is.

design.json records the parameter file's hash and every key's value, and the producer
hash: sha256 over the design program (generated/program/), the templates and the printer's
code. Every command that uses a generated controller calls `fresh_folder` first. It needs
no sympy and no CasADi (a few milliseconds): it compares the keys that shape the
controller (every table but [hardware], which only the simulated loop reads, and of
[hardware] the keys that shape the C: derive/params.py SHAPING_HARDWARE) and the producer
hash with what design.json recorded.
"""

from __future__ import annotations

import ast
import hashlib
import json
from functools import cache
from pathlib import Path

from codegen.paths import GENERATED_DIR, REPO, folder
from derive.errors import UserError
from derive.params import CONTROLLER_TABLES, SHAPING_HARDWARE, Params, load, values
from derive.record import ControllerRecord, RecordError

TEMPLATES = Path(__file__).parent / "templates"
PRODUCERS = ("codegen/hoist.py", "codegen/kernels.py", "codegen/printers.py")  # sympy -> CasADi -> text
PROGRAM_DIR = "program"


class StaleController(UserError):
    """A generated controller that was not made from the parameter file or code as they are."""


def _code_text(path: Path) -> str:
    """A module's code without comments and docstrings (what it does, not what it says)."""
    return _stripped(path.read_text())


@cache
def _stripped(source: str) -> str:  # by the text itself: an edited file is parsed afresh
    tree = ast.parse(source)
    for node in ast.walk(tree):
        body = getattr(node, "body", None)
        if (isinstance(body, list) and body and isinstance(body[0], ast.Expr)
                and isinstance(body[0].value, ast.Constant) and isinstance(body[0].value.value, str)):
            body[0] = ast.Pass()
    return ast.dump(tree)


def producer_hash(program_source: str) -> str:
    """sha256 over the design program's text, the templates and the printer's code. What else
    shapes a file (the blocks of derive/controller.py, the parameters) shows in its content,
    which `balance check` compares in full."""
    digest = hashlib.sha256(program_source.encode())
    for tpl in sorted(TEMPLATES.glob("*.jinja")):
        digest.update(tpl.read_bytes())
    for rel in PRODUCERS:
        digest.update(_code_text(REPO / rel).encode())
    return digest.hexdigest()


def design_module_file(design: str) -> str:
    from derive.designs import spec

    return f"{spec(design).module}.py"


@cache
def committed_producer(design: str) -> str:
    """The producer hash of the committed design program with today's templates and printer."""
    return producer_hash((GENERATED_DIR / PROGRAM_DIR / design_module_file(design)).read_text())


def record(p: Params, producer: str) -> dict[str, object]:
    """design.json's "provenance": what `fresh_folder` compares."""
    return {"params_path": params_path(Path(p.path)), "params_sha256": p.sha256,
            "producer": producer, "values": values(p)}


def params_path(path: Path) -> str:
    """A parameter file as design.json names it: relative to the repository where inside it."""
    try:
        return str(path.resolve().relative_to(REPO))
    except ValueError:
        return str(path.resolve())


def check_owner(out: Path, p: Params) -> None:
    """Refuse to write a controller over one that another parameter file of the same name owns."""
    manifest = out / "design.json"
    if not manifest.exists():
        return
    try:
        owner = json.loads(manifest.read_text()).get("provenance", {}).get("params_path")
    except (OSError, json.JSONDecodeError, AttributeError):
        return
    if owner and owner != params_path(Path(p.path)):
        raise UserError(f"{repo_relative(out)}/ belongs to {owner}; {p.path} has the same name: rename it "
                        f"(the folder is named after the file)")


def _controller_keys(recorded: dict[str, object]) -> dict[str, object]:
    return {k: v for k, v in recorded.items()
            if k.split(".")[0] in CONTROLLER_TABLES or k in SHAPING_HARDWARE}


def changed_keys(recorded: dict[str, object], now: dict[str, object]) -> list[str]:
    """`table.key old -> new` for every key that shapes the controller and differs."""
    old, new = _controller_keys(recorded), _controller_keys(now)
    return [f"{k} {old.get(k, '(absent)')} -> {new.get(k, '(absent)')}"
            for k in sorted(set(old) | set(new)) if old.get(k) != new.get(k)]


def repo_relative(path: Path) -> str:
    try:
        return str(path.resolve().relative_to(REPO))
    except ValueError:
        return str(path)


def fix_command(params: Path, design: str) -> str:
    return f"balance generate --params {params} --design {design}"


def fresh_folder(params: Path, design: str, root: Path = GENERATED_DIR,
                 loaded: Params | None = None) -> Path:
    """<root>/<design>/<stem>/ when it was generated from `params` as the file is now and from
    today's program, templates and printer; else StaleController, one line that says why.
    `loaded`: the file, if the caller has read it already."""
    p = loaded if loaded is not None else load(params)
    out = root / folder(p.stem, design)
    fix = fix_command(params, design)
    manifest = out / "design.json"
    if not manifest.exists():
        raise StaleController(f"{repo_relative(out)}/: never generated for {params} ({design} design); "
                              f"run `{fix}`")
    try:
        recorded = ControllerRecord.from_json(manifest.read_text(), repo_relative(manifest)).provenance
    except OSError as exc:
        raise StaleController(f"{repo_relative(manifest)}: unreadable ({exc}); run `{fix}`") from None
    except RecordError as exc:
        raise StaleController(f"{exc} (`{fix}`)") from None
    owner = recorded.get("params_path")
    if owner and owner != params_path(params):
        raise StaleController(f"{repo_relative(out)}/ was generated for {owner}, not for {params}: "
                              f"give your file another name and run `balance generate --params "
                              f"<it> --design {design}`")
    changed = changed_keys(recorded.get("values", {}), values(p))
    if changed:
        raise StaleController(f"{repo_relative(out)}/ is stale for {params}: {', '.join(changed)}; "
                              f"run `{fix}`")
    producer = committed_producer(design)
    if recorded.get("producer") != producer:
        made_by = str(recorded.get("producer"))[:16]
        raise StaleController(
            f"{repo_relative(out)}/ is stale for {params}: made by producer {made_by}, the "
            f"derivation program, templates and printer are now {producer[:16]}; run `{fix}`")
    return out
