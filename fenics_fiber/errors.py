"""The base of every error that reaches a user as one line (exit 2): bad input, a file that
fails its check, an output directory that cannot be used. Its str() is that line and names
the key, file or directory."""


class FiberError(Exception):
    """An error the command line reports in one line; str() names the key, file or
    directory."""
