"""The one exception type for bad user input.

The CLI turns it into a one-line message and exit code 2; library callers can
catch it. Messages name the problem and the fix.
"""


class InputError(ValueError):
    """Input from the user (file, parameter, option) that cannot be used as given."""
