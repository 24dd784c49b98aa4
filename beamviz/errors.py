"""The exceptions that reach the user as one clean line (and exit code 2)."""

from __future__ import annotations


class BeamvizInputError(Exception):
    """Bad input from the user: a scene file, a command-line value, a mesh or grid file.

    The command line prints ``str(error)`` on one line and exits with status 2.
    """


class SceneError(BeamvizInputError):
    """A problem in a scene description, located by file and key path.

    Parameters
    ----------
    source : str
        The scene file (or ``"<dict>"`` for scenes built in code).
    key : str
        Dotted key path with list indices, e.g. ``medium[0].sigma_s``; empty for the whole file.
    problem : str
        What is wrong and what to change.
    """

    def __init__(self, source: str, key: str, problem: str) -> None:
        self.source = source
        self.key = key
        self.problem = problem
        where = f"{source}: {key}" if key else source
        super().__init__(f"{where}: {problem}")
