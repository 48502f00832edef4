"""Calls that do not match a public signature raise :class:`~contopt.ArgumentError`.

Python reports a missing, an unexpected or a surplus argument as a bare ``TypeError``
naming only the function. The public entry points of contopt are wrapped by
:func:`checked` so that such a call raises :class:`~contopt.exceptions.ArgumentError`
(a :class:`~contopt.exceptions.InputError` and a ``TypeError``), whose message names
the entry point, its signature and what was wrong. The wrapper costs one ``try`` on a
call that binds: the signature is bound again only after a ``TypeError``, to tell a
call that did not match from a ``TypeError`` raised inside (which goes on unchanged).
"""

from __future__ import annotations

import functools
import inspect
from collections.abc import Callable
from typing import Any, TypeVar

from contopt.exceptions import ArgumentError

F = TypeVar("F", bound=Callable[..., Any])
C = TypeVar("C", bound=type)


def _mismatch(
    func: Callable[..., Any], args: tuple[Any, ...], kwargs: dict[str, Any]
) -> str | None:
    """Why ``func(*args, **kwargs)`` does not bind, or None when it does."""
    try:
        inspect.signature(func).bind(*args, **kwargs)
    except TypeError as exc:
        return str(exc)
    return None


def _shown(func: Callable[..., Any], name: str) -> str:
    """``name(a, b=1, *, c=None)``: the signature without annotations (and ``self``)."""
    sig = inspect.signature(func)
    params = list(sig.parameters.values())
    if params and params[0].name in ("self", "cls"):
        params = params[1:]
    bare = [p.replace(annotation=inspect.Parameter.empty) for p in params]
    return name + str(sig.replace(parameters=bare, return_annotation=inspect.Signature.empty))


def checked(func: F, name: str | None = None) -> F:
    """``func`` raising :class:`ArgumentError` for a call that does not match it."""
    shown = name or func.__qualname__

    @functools.wraps(func)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        try:
            return func(*args, **kwargs)
        except TypeError as exc:
            why = _mismatch(func, args, kwargs)
            if why is None or isinstance(exc, ArgumentError):
                raise
            raise ArgumentError(shown, _shown(func, shown), why) from None

    return wrapper  # type: ignore[return-value]


def checked_init(cls: C) -> C:
    """``cls`` whose constructor raises :class:`ArgumentError` for a call that does not
    match it (class decorator; outermost, after ``@dataclass``)."""
    cls.__init__ = checked(cls.__init__, cls.__name__)  # type: ignore[misc]
    return cls
