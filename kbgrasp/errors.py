"""Exceptions kbgrasp raises for problems a user can fix."""


class UserError(Exception):
    """Bad input from the user (a path, a file, an option); the CLI prints it in one line."""
