from __future__ import annotations

from pathlib import Path

import pytest

from sim.study.parallel import one_blas_thread

one_blas_thread()  # the test workers fill the cores: one BLAS thread in each, and in the commands they run

REPO = Path(__file__).resolve().parent.parent
PARAMS = sorted((REPO / "params").glob("*.toml"))


@pytest.fixture(scope="session")
def scenario1() -> Path:
    return REPO / "params" / "scenario1.toml"


def pytest_addoption(parser: pytest.Parser) -> None:
    parser.addoption("--update-golden", action="store_true",
                     help="rewrite the golden files from the current code")


@pytest.fixture(scope="session")
def update_golden(request: pytest.FixtureRequest) -> bool:
    return bool(request.config.getoption("--update-golden"))


@pytest.fixture(autouse=True)
def repeatable_sympy():
    """sympy's generator (the random points of its factoring) seeded per test, as
    codegen/programs.py seeds it for generate and check: every test takes the same path."""
    import sympy.core.random as sympy_random

    from codegen.programs import DERIVATION_SEED

    sympy_random.seed(DERIVATION_SEED)


def free_port() -> int:
    """A TCP port on localhost nobody listens on (for a QEMU chardev)."""
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def qemu_board(elf: Path, port: int):  # noqa: ANN201 (subprocess.Popen)
    """An image under QEMU's netduinoplus2 standing in for the board: its USART1 on a TCP
    chardev at `port` (socket://127.0.0.1:PORT for pyserial), USART2 unconnected."""
    import subprocess

    from sim.board.pil import qemu

    return subprocess.Popen([qemu(), "-M", "netduinoplus2", "-nographic", "-monitor", "none",
                             "-kernel", str(elf), "-serial", f"tcp:127.0.0.1:{port},server=on,wait=off",
                             "-serial", "null"], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
