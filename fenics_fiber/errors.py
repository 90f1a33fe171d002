"""The base of every error that reaches a user as one line: bad input, a file that fails its
check, an output directory that cannot be used. Its str() is that line and names the key, file
or directory; `exit_code` is the command line's exit status for it."""


class FenicsFiberError(Exception):
    """An error reported in one line; str() names the key, file or directory. The command
    line prints `fenics-fiber: error: <str>` and exits with `exit_code`."""
    exit_code = 2

    def __reduce__(self):
        """Picklable whatever the subclass's __init__ takes (a worker process or an MPI rank
        sends it back): rebuilt from its line and attributes."""
        return _rebuild, (type(self), str(self), self.__dict__)


def _rebuild(cls, line: str, attributes: dict) -> FenicsFiberError:
    err = cls.__new__(cls)
    Exception.__init__(err, line)
    err.__dict__.update(attributes)
    return err
