"""The one exception hierarchy. The `balance` command turns a BalanceError into one line on
stderr and its exit code; anything else is a bug and keeps its traceback."""


class BalanceError(Exception):
    """Base of every error the toolchain reports to its user; str() is the line shown."""

    exit_code = 1


class UserError(BalanceError):
    """Bad input: a parameter file, a command-line option, a folder that cannot be written."""

    exit_code = 2


class UsageError(UserError):
    """A command-line option that cannot be used."""


class SetupError(UsageError, ValueError):
    """A simulation that cannot run as asked: the same line from the Python API
    (sim.loop.simulate) and from the command line, in the command line's words."""


class ToolchainMissing(BalanceError):
    """A program the command needs is not installed; the message names the Debian package."""

    exit_code = 3


def require_tool(name: str, packages: str, why: str = "make setup does") -> str:
    """The path of a program on PATH, or ToolchainMissing naming the Debian packages."""
    import shutil

    path = shutil.which(name)
    if path is None:
        raise ToolchainMissing(f"{name} not found: install the Debian package {packages} ({why})")
    return path


class ToolFailure(BalanceError):
    """A tool ran and failed: the generated C does not compile, the target image faulted."""
