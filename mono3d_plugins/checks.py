"""Argument checks shared by every room: one wording for the errors a config mistake raises."""
from typing import Any, Iterable, Optional

__all__ = ['check_choice']


def check_choice(name: str, value: Any, choices: Iterable, where: Optional[str] = None) -> None:
    """Raise ``ValueError('<where>: <name> must be one of <choices>, got <value!r>')`` unless
    ``value`` is one of ``choices`` (a tuple, or the keys of a dict).

    Args:
        name: the argument's name, as the user writes it in a config.
        value: the value given.
        choices: the allowed values; shown as a tuple in the message.
        where: the class or function that takes the argument (the message's prefix), or None.
    """
    choices = tuple(choices)
    if value not in choices:
        prefix = f'{where}: ' if where else ''
        raise ValueError(f'{prefix}{name} must be one of {choices}, got {value!r}')
