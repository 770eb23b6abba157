"""The design registry (derive/designs/): one file per design, discovered; a fourth design is
one new file, and the whole pipeline takes it."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys

import pytest

from codegen.programs import design
from derive.controller import state_names
from derive.designs import DEFAULT_DESIGN, DESIGNS, REGISTRY, spec
from derive.params import load

from ..conftest import PARAMS, REPO

TOY = '''"""A toy fourth design: the corrected design with the plain Eq. 37 law."""

from derive.designs.loops.cart_tilt import LOOP
from derive.designs.spec import DesignSpec

SPEC = DesignSpec(
    name="toy-plain", order=4, summary="corrected, with the plain adaptive law",
    model="derived", paper_simplification=False, ignored_robot_keys=(),
    loop=LOOP, reference_model="own", adaptation="published", float_rtol=5e-5,
)
'''


def test_the_registry_lists_the_shipped_designs_in_order():
    assert DESIGNS == ("paper", "corrected", "ankle-assist", "gyro-lqg")
    assert DEFAULT_DESIGN in REGISTRY
    assert [s.order for s in REGISTRY.values()] == sorted(s.order for s in REGISTRY.values())


def test_a_spec_states_its_loop_state_and_cascade():
    p = load(PARAMS[0])
    assert state_names(design(p, "ankle-assist")) == ("eta", "xi", "x_m1", "x_m2", "k_x1", "k_x2",
                                                      "k_r", "started")
    paper = state_names(design(p, "paper"))
    assert paper[0] == "eta" and "xi" not in paper
    lqg = state_names(design(p, "gyro-lqg"))  # its order and delay ring come from the file
    assert lqg[0] == "xi0" and "ring1_tau" in lqg and lqg[-1] == "started"
    assert [s.cascade for s in REGISTRY.values()] == [True, True, False, False]
    assert spec("paper").ignored_robot_keys == ("I_c", "h")


def test_an_unknown_design_is_named():
    with pytest.raises(ValueError, match="unknown design 'nope'"):
        spec("nope")


def _copy_of_the_repository(dest):
    listed = subprocess.run(["git", "ls-files", "--cached", "--others", "--exclude-standard", "-z"],
                            cwd=REPO, capture_output=True, check=True).stdout.decode().split("\0")
    for rel in filter(None, listed):
        source = REPO / rel
        if source.is_file():
            (dest / rel).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(source, dest / rel)
    return dest


@pytest.mark.slow
def test_a_fourth_design_is_one_new_file(tmp_path):
    """In a copy of the repository, the toy design's file alone: generate derives its program
    and writes its controller, SIL runs its C against its Python."""
    repo = _copy_of_the_repository(tmp_path / "repo")
    (repo / "derive" / "designs" / "toy_plain.py").write_text(TOY)

    def balance(*args):
        run = subprocess.run([sys.executable, "-m", "balance", *args], cwd=repo,
                             capture_output=True, text=True, env={"PYTHONPATH": str(repo),
                                                                  "PATH": "/usr/bin:/bin"})
        assert run.returncode == 0, run.stderr
        return run.stdout

    balance("generate", "--params", "params/scenario1.toml", "--design", "toy-plain")
    folder = repo / "generated" / "toy-plain" / "scenario1"
    data = json.loads((folder / "design.json").read_text())
    assert data["design"] == "toy-plain" and data["mrac"]["adaptation"] == {"law": "Eq. 37 as published"}
    assert (repo / "generated" / "program" / "design_toy_plain.py").is_file()
    sil = json.loads(balance("sil", "--params", "params/scenario1.toml", "--design", "toy-plain",
                             "--json"))
    assert sil["status_mismatches"] == 0 and max(sil["max_rel_diff"].values()) < 5e-5
    assert not (REPO / "generated" / "toy-plain").exists()


def test_discovery_takes_every_plug_in_but_the_skipped_and_refuses_two_of_one_name(tmp_path):
    """derive/designs/spec.py discover, on a folder of its own."""
    from derive.designs.spec import discover

    folder = tmp_path / "pkg" / "plugins"
    folder.mkdir(parents=True)
    for name in ("a", "b", "spec"):
        (folder / f"{name}.py").write_text("")
    found = discover(folder, lambda m: m.upper(), lambda plugin: plugin, frozenset({"spec"}))
    assert found == {"A": "A", "B": "B"}
    with pytest.raises(ValueError, match="pkg/plugins/: two plug-ins are named 'same'"):
        discover(folder, lambda m: "same", lambda plugin: plugin)
