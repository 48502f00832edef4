"""A signal raised inside a compiled call, recovered as itself.

A Python signal handler that raises (contopt's SIGTERM handler, Ctrl-C's
``KeyboardInterrupt``) while a Numba ``nopython`` kernel runs makes CPython report
``SystemError: ... returned a result with an exception set``, with the handler's exception
as its cause, possibly through another such ``SystemError`` (Numba's ``_numba_unpickle``,
when the signal lands while a cached kernel's constants are unpickled). See PITFALLS.md.
"""

from __future__ import annotations


def raised_within(exc: BaseException) -> BaseException | None:
    """The first exception in the cause (or context) chain of ``exc`` that is not a
    ``SystemError``; None when the chain has none (a genuine ``SystemError``)."""
    inner: BaseException | None = exc
    while isinstance(inner, SystemError):
        inner = inner.__cause__ or inner.__context__
    return inner


__all__ = ["raised_within"]
