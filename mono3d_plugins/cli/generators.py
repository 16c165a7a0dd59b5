"""The tail the ``mono3d-synth*`` generators share: a ``ValueError`` from the generator becomes
argparse's one-line usage error (exit status 2, nothing else printed)."""
import argparse
from typing import Any, Callable, TypeVar

__all__ = ['generate_or_usage_error']

T = TypeVar('T')


def generate_or_usage_error(parser: argparse.ArgumentParser, generate: Callable[..., T],
                            *args: Any, **kwargs: Any) -> T:
    """Return ``generate(*args, **kwargs)``; a ``ValueError`` it raises (a bad count, seed,
    camera, ...) exits through ``parser.error`` with the error's message."""
    try:
        return generate(*args, **kwargs)
    except ValueError as exc:
        parser.error(str(exc))
