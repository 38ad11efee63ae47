"""The package's error types.

Every error a user can provoke with bad input is a :class:`TaichiMRError`; the
command line turns it into one line on stderr and exit code 2.
"""


class TaichiMRError(Exception):
    """Base class of every error raised on purpose by taichi_mr."""


class SceneError(TaichiMRError, ValueError):
    """A scene (or a parameter passed through the API) is invalid."""


class NumericalError(TaichiMRError, RuntimeError):
    """The computation cannot continue: NaN/Inf, a broken bound, a full lattice."""


class CapacityError(NumericalError):
    """The vorticity support reached the edge of the lattice's index range."""
