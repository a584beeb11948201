"""Exceptions that the command line turns into one clear message (never a deep traceback), and the
checks every reader shares (:func:`check_positive`, :func:`check_input_file`, :func:`reading`)."""

from contextlib import contextmanager


class FemGrainsError(Exception):
    """Base class of every error fem-grains reports to a user."""


class InputError(FemGrainsError, ValueError):
    """Bad input: a parameter out of range, a corrupt file, an unknown scene key, a bad mesh."""


class InstabilityError(FemGrainsError, RuntimeError):
    """The explicit integration diverged (time step above the stable one, penalty too stiff...).

    The message names the cause and the stable value; ``last_good`` is the path of the last good
    state written to disk (or None).
    """

    def __init__(self, message: str, last_good: str | None = None):
        super().__init__(message if last_good is None else f"{message}\nlast good state: {last_good}")
        self.last_good = last_good


class RunInterrupted(FemGrainsError, RuntimeError):
    """A run stopped on request (SIGTERM, Ctrl-C) after writing a checkpoint.

    ``path`` is the checkpoint written (``fem-grains run ... --resume`` continues from it).
    """

    def __init__(self, message: str, path: str | None = None):
        super().__init__(message)
        self.path = path


def check_positive(value, what: str, where: str = "", *, allow_zero: bool = False) -> float:
    """``value`` as a float, or an :class:`InputError` naming it unless it is finite and > 0.

    Parameters
    ----------
    value
        The number to check (anything ``float()`` accepts).
    what
        What it is, with its unit where it has one (``"Young's modulus E (Pa)"``).
    where
        The owner named first in the message (``"material 'sand'"``, ``"hertz"``); optional.
    allow_zero
        Accept 0 as well (>= 0).
    """
    prefix = f"{where}: " if where else ""
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise InputError(f"{prefix}{what} {value!r} is not a number") from None
    if v != v or v in (float("inf"), float("-inf")) or v < 0.0 or (v == 0.0 and not allow_zero):
        need = ">= 0" if allow_zero else "> 0"
        raise InputError(f"{prefix}{what} must be finite and {need}, got {value!r}")
    return v


def one_line(text) -> str:
    """``text`` (an exception or a string) on one line: what the command line prints."""
    return " ".join(str(text).split())


def check_input_file(path, what: str):
    """``path`` as a :class:`~pathlib.Path`, or an :class:`InputError` unless it is a non-empty file.

    Parameters
    ----------
    path
        The file.
    what
        What it should hold (``"TIFF stack"``, ``"mesh"``), named in the message.
    """
    from pathlib import Path

    p = Path(path)
    if not p.exists():
        raise InputError(f"{what} {p}: no such file")
    if not p.is_file():
        raise InputError(f"{what} {p}: not a file")
    if p.stat().st_size == 0:
        raise InputError(f"{what} {p}: the file is empty")
    return p


@contextmanager
def reading(path, what: str):
    """Context manager around the library call that parses a file: any error it raises (a
    corrupt, truncated or foreign file makes tifffile, numpy, h5py, gmsh or dolfinx raise
    their own exceptions) becomes one :class:`InputError` naming the file and the problem.

    An :class:`InputError` raised inside passes unchanged; so do KeyboardInterrupt and
    SystemExit (not Exceptions). Usage: ``with reading(path, "TIFF stack"): data = imread(path)``.
    """
    try:
        yield
    except InputError:
        raise
    except Exception as err:
        why = "the file is too large for memory" if isinstance(err, MemoryError) else \
            f"{type(err).__name__}: {one_line(err)}"
        raise InputError(f"{what} {path}: cannot read it; the file is corrupt, truncated or of another "
                         f"format ({why})") from None
