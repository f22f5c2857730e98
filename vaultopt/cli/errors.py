"""The error of bad command-line input: reported as one line, exit status 2."""


class UserError(Exception):
    """Bad input on the command line: one line on stderr, exit 2, nothing written."""
