"""The one exception type for bad user input.

Every value that enters from outside (TOML, CLI flags, scenario files, the HMI's API) is checked
where it enters; a failure raises :class:`InputError` with a one-line message that names the field
and what is allowed. The CLI turns it into ``ballplate: error: ...`` and exit code 2.
"""


class InputError(ValueError):
    """Bad input from the user: the message names the field and the allowed values."""
