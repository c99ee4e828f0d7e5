"""The one exception type that reaches the user.

Anything raised as :class:`InputError` is printed by the CLI as a single line and exits with
code 2.  Its message must name the offending parameter and the allowed values or range.
"""


class InputError(ValueError):
    """Bad input: a file, a parameter, a unit, a region, a model that cannot be solved."""
