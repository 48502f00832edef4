"""Malformed-input campaign: a seeded catalogue of bad calls to every public entry point.

Each :class:`Probe` names an entry point, the argument it spoils and how (a NaN, a
wrong shape, complex or string data, swapped bounds, an asymmetric W, an unknown
solver, ...), and builds the call from a seeded generator, the other arguments
valid. A handful of *controls* are the same calls left well-formed: they must
answer, which shows the classification can see an answer.

:func:`classify` runs one call and says what it did: raised a contopt error (the
aim), raised a foreign exception, or returned an answer (silent). Crashes are seen by
the process pool that runs the cases (:mod:`contopt.runtime.processes`).
"""

from __future__ import annotations

import traceback
import warnings
from collections.abc import Callable
from dataclasses import dataclass
from functools import lru_cache
from typing import Any

import numpy as np

import contopt
from contopt import Inequality, Task
from contopt.solvers import backends as qp_backends
from contopt.verification.robustness.adapters import adapter_rows

N = 7  # joints of the stacks
M = 3  # rows of the operators' matrices
Rng = np.random.Generator
Thunk = Callable[[], Any]
Defect = Callable[[Any, Rng], Any]


@dataclass(frozen=True)
class Probe:
    """One kind of bad call: ``build(rng)`` returns the call, ready to run."""

    entry: str
    argument: str
    defect: str
    build: Callable[[Rng], Thunk]
    control: bool = False


# ------------------------------------------------------------------ spoilt values


def _with(value: float) -> Defect:
    def spoil(v: Any, rng: Rng) -> Any:
        a = np.array(v, dtype=float, copy=True)
        a.flat[int(rng.integers(a.size))] = value
        return a

    return spoil


def _ragged(v: Any, rng: Rng) -> Any:
    a = np.atleast_1d(np.asarray(v, dtype=float))
    rows = a.reshape(a.shape[0], -1).tolist()
    rows[-1] = rows[-1][:-1] if len(rows[-1]) > 1 else rows[-1] + [1.0]
    return rows if a.ndim > 1 else [rows[0], [1.0, 2.0]]


#: Defects common to every array argument: non-finite, huge, non-real or unreadable data.
ARRAY_DATA: dict[str, Defect] = {
    "NaN entry": _with(np.nan),
    "+inf entry": _with(np.inf),
    "-inf entry": _with(-np.inf),
    "huge entry (1e305)": _with(1e305),
    "complex entries": lambda v, r: np.asarray(v) + 1j * r.standard_normal(np.shape(v)),
    "numeric strings": lambda v, r: np.asarray(v).astype(str),
    "ragged nested list": _ragged,
    "None": lambda v, r: None,
    "a dict": lambda v, r: {"a": 1.0},
    "object array": lambda v, r: np.array([object()] * max(1, np.size(v)), dtype=object),
}
MATRIX_SHAPE: dict[str, Defect] = {
    "1-D instead of 2-D": lambda v, r: np.asarray(v).ravel(),
    "3-D instead of 2-D": lambda v, r: np.asarray(v)[None],
    "a scalar": lambda v, r: 1.0,
}
SIZED_MATRIX: dict[str, Defect] = {
    "one row too many": lambda v, r: np.vstack([v, np.asarray(v)[:1]]),
    "one column too many": lambda v, r: np.hstack([v, np.asarray(v)[:, :1]]),
}
VECTOR_SHAPE: dict[str, Defect] = {
    "2-D instead of 1-D": lambda v, r: np.asarray(v)[:, None],
}
SIZED_VECTOR: dict[str, Defect] = {
    "one entry too many": lambda v, r: np.append(v, 0.5),
    "one entry too few": lambda v, r: np.asarray(v)[:-1],
}
#: A scalar or m entries (bounds, bands, joint ranges): NaN refused, inf may be legal.
BROADCAST: dict[str, Defect] = {
    "NaN entry": _with(np.nan),
    "wrong number of entries": lambda v, r: np.append(np.broadcast_to(v, (M,)), 0.5),
    "column (m, 1)": lambda v, r: np.broadcast_to(v, (M,))[:, None],
    "complex entries": lambda v, r: np.asarray(v) + 1j,
    "numeric strings": lambda v, r: np.asarray(v).astype(str),
    "ragged nested list": lambda v, r: [[1.0], [1.0, 2.0]],
    "None": lambda v, r: None,
    "a dict": lambda v, r: {"a": 1.0},
}
POSITIVE: dict[str, Defect] = {
    "zero": lambda v, r: 0.0,
    "negative": lambda v, r: -abs(float(v)) - 0.5,
    "NaN": lambda v, r: float("nan"),
    "+inf": lambda v, r: float("inf"),
    "numeric string": lambda v, r: str(float(v)),
    "None": lambda v, r: None,
    "complex": lambda v, r: complex(float(v), 1.0),
    "list of two": lambda v, r: [float(v), float(v)],
    "array of two": lambda v, r: np.array([float(v), float(v)]),
}
NONNEG = {k: f for k, f in POSITIVE.items() if k != "zero"}
COUNT: dict[str, Defect] = {
    "zero": lambda v, r: 0,
    "negative": lambda v, r: -4,
    "float": lambda v, r: 16.5,
    "NaN": lambda v, r: float("nan"),
    "numeric string": lambda v, r: "16",
    "None": lambda v, r: None,
}
ACTIVATION: dict[str, Defect] = {
    "above 1": _with(1.5),
    "below 0": _with(-0.25),
    "NaN entry": _with(np.nan),
    "+inf entry": _with(np.inf),
    "complex entries": lambda v, r: np.asarray(v) + 0.1j,
    "numeric strings": lambda v, r: np.asarray(v).astype(str),
    **SIZED_VECTOR,
    **VECTOR_SHAPE,
}
KINDS: dict[str, dict[str, Defect]] = {
    "any": {k: ARRAY_DATA[k] for k in ARRAY_DATA if "inf" not in k and "huge" not in k},
    "matrix": {**ARRAY_DATA, **MATRIX_SHAPE},
    "sized_matrix": {**ARRAY_DATA, **MATRIX_SHAPE, **SIZED_MATRIX},
    "vector": {**ARRAY_DATA, **VECTOR_SHAPE},
    "sized_vector": {**ARRAY_DATA, **VECTOR_SHAPE, **SIZED_VECTOR},
    "broadcast": BROADCAST,
    "positive": POSITIVE,
    "nonneg": NONNEG,
    "count": COUNT,
    "activation": ACTIVATION,
}
# Optional arguments: ``None`` is their documented default, not a defect.
for _kind in ("nonneg", "count", "sized_vector"):
    KINDS[f"optional_{_kind}"] = {k: f for k, f in KINDS[_kind].items() if k != "None"}

# ------------------------------------------------------------------ valid calls


def _spd(rng: Rng, n: int = N) -> np.ndarray:
    B = rng.standard_normal((n, n))
    return B @ B.T + n * np.eye(n)


def _sym_activation(rng: Rng, n: int) -> np.ndarray:
    Q, _ = np.linalg.qr(rng.standard_normal((n, n)))
    return (Q * rng.uniform(0.0, 1.0, n)) @ Q.T


def _stack(rng: Rng, n: int = N) -> list[Any]:
    q = rng.uniform(-0.8, 0.8, n)
    return [
        Inequality(np.eye(n), q, -np.ones(n), np.ones(n), buffer=0.1, gain=10.0, name="limits"),
        Task(rng.standard_normal((3, n)), rng.standard_normal(3), name="task"),
        Task(np.eye(n), rng.standard_normal(n), name="posture"),
    ]


def _call(fn: Callable[..., Any], kwargs: dict[str, Any]) -> Thunk:
    return lambda: fn(**kwargs)


#: entry name -> (valid keyword arguments from a generator, function, argument kinds).
Entry = tuple[Callable[[Rng], dict[str, Any]], Callable[..., Any], dict[str, str]]


def _entries() -> dict[str, Entry]:
    ci = {"rcond": "optional_nonneg", "damping": "nonneg"}
    return {
        "transition": (
            lambda r: {"x": r.uniform(-1.0, 2.0, 5), "beta": 0.5},
            contopt.transition,
            {"x": "any", "beta": "positive"},
        ),
        "joint_limit_activation": (
            lambda r: {"q": r.uniform(-1, 1, M), "q_min": -1.0, "q_max": np.ones(M), "beta": 0.3},
            contopt.joint_limit_activation,
            {"q": "vector", "q_min": "broadcast", "q_max": "broadcast", "beta": "positive"},
        ),
        "bound_activations": (
            lambda r: {"e": r.uniform(-1, 1, M), "lower": -1.0, "upper": np.ones(M), "buffer": 0.2},
            contopt.bound_activations,
            {"e": "vector", "lower": "broadcast", "upper": "broadcast", "buffer": "broadcast"},
        ),
        "continuous_inverse": (
            lambda r: {"J": r.standard_normal((M, N)), "h": r.uniform(0, 1, M), "max_subsets": 64},
            contopt.continuous_inverse,
            {"J": "matrix", "h": "activation", **ci, "max_subsets": "optional_count"},
        ),
        "continuous_inverse_left": (
            lambda r: {"Q": r.standard_normal((M, N)), "W": _sym_activation(r, M)},
            contopt.continuous_inverse_left,
            {"Q": "matrix", "W": "sized_matrix", "sym_tol": "nonneg", "eig_tol": "nonneg", **ci},
        ),
        "continuous_inverse_right": (
            lambda r: {"J": r.standard_normal((M, N)), "W": _sym_activation(r, N)},
            contopt.continuous_inverse_right,
            {"J": "matrix", "W": "sized_matrix", "sym_tol": "nonneg", "eig_tol": "nonneg", **ci},
        ),
        "null_space_projector": (
            lambda r: {"J": r.standard_normal((M, N)), "h": r.uniform(0, 1, M)},
            contopt.null_space_projector,
            {"J": "matrix", "h": "activation", **ci},
        ),
        "InverseOptions": (
            lambda r: {"rcond": 1e-10, "damping": 0.01, "max_subsets": 64},
            contopt.InverseOptions,
            {**ci, "max_subsets": "count"},
        ),
        "Task": (
            lambda r: {
                "J": r.standard_normal((M, N)),
                "ref": r.standard_normal(M),
                "activation": r.uniform(0, 1, M),
                "weight": 2.0,
            },
            contopt.Task,
            {
                "J": "matrix",
                "ref": "sized_vector",
                "activation": "activation",
                "weight": "positive",
            },
        ),
        "Inequality": (
            lambda r: {
                "J": r.standard_normal((M, N)),
                "value": r.uniform(-0.5, 0.5, M),
                "lower": -np.ones(M),
                "upper": 1.0,
                "buffer": 0.1,
                "gain": 5.0,
                "velocity": r.standard_normal(M),
                "drift": r.standard_normal(M),
            },
            contopt.Inequality,
            {
                "J": "matrix",
                "value": "sized_vector",
                "lower": "broadcast",
                "upper": "broadcast",
                "buffer": "broadcast",
                "gain": "positive",
                "velocity": "optional_sized_vector",
                "drift": "optional_sized_vector",
            },
        ),
        "VelocityLimit": (
            lambda r: {"J": r.standard_normal((M, N)), "lower": -np.ones(M), "upper": 2.0},
            contopt.VelocityLimit,
            {"J": "matrix", "lower": "broadcast", "upper": "broadcast"},
        ),
        "VelocityLimit.joints": (
            lambda r: {"vmax": r.uniform(0.5, 2.0, N)},
            contopt.VelocityLimit.joints,
            {"vmax": "vector"},
        ),
    }


def _argument_probes(name: str, entry: Entry) -> list[Probe]:
    valid, fn, kinds = entry
    out = [Probe(name, "-", "well-formed (control)", lambda r: _call(fn, valid(r)), True)]
    for arg, kind in kinds.items():
        for defect, spoil in KINDS[kind].items():

            def build(r: Rng, arg: str = arg, spoil: Defect = spoil) -> Thunk:
                kw = valid(r)
                default = {"rcond": 1e-10, "damping": 0.0, "sym_tol": 1e-9, "eig_tol": 1e-9}
                kw[arg] = spoil(kw.get(arg, default.get(arg, 1e-10)), r)
                return _call(fn, kw)

            out.append(Probe(name, arg, defect, build))
    return out


def _signature_probes() -> list[Probe]:
    """Calls that do not match the entry point's signature (issue: Python's own
    ``TypeError`` came out): an unknown keyword, the first argument left out, one
    positional argument too many; on the operators, the constructors, ``make_solver``,
    ``solve_velocity`` / ``solve_torque`` (the functions and the methods) and
    :class:`~contopt.PreparedStack`."""
    ents: dict[str, tuple[Callable[[Rng], dict[str, Any]], Callable[..., Any]]] = {
        k: (v[0], v[1]) for k, v in _entries().items()
    }
    solver = "continuous"

    def method(name: str) -> Callable[..., Any]:
        return lambda *a, **k: getattr(contopt.make_solver(solver), name)(*a, **k)

    ents["make_solver"] = (lambda r: {"name": solver}, contopt.make_solver)
    ents["solve_velocity"] = (lambda r: {"tasks": _stack(r)}, contopt.solve_velocity)
    ents["solve_torque"] = (lambda r: {"tasks": _stack(r), "A": _spd(r)}, contopt.solve_torque)
    ents["StackSolver.solve_velocity"] = (lambda r: {"tasks": _stack(r)}, method("solve_velocity"))
    ents["StackSolver.solve_torque"] = (
        lambda r: {"tasks": _stack(r), "A": _spd(r)},
        method("solve_torque"),
    )
    ents["PreparedStack"] = (lambda r: {"tasks": _stack(r)}, contopt.PreparedStack)
    out: list[Probe] = []
    for name, (valid, fn) in ents.items():

        def unknown(r: Rng, valid: Any = valid, fn: Any = fn) -> Thunk:
            return _call(fn, {**valid(r), "tol": 1e-3})

        def missing(r: Rng, valid: Any = valid, fn: Any = fn) -> Thunk:
            kw = valid(r)
            kw.pop(next(iter(kw)))
            return _call(fn, kw)

        def surplus(r: Rng, valid: Any = valid, fn: Any = fn) -> Thunk:
            args = list(valid(r).values())
            return lambda: fn(*args, *([None] * 8))

        for defect, build in (
            ("unknown keyword 'tol'", unknown),
            ("first argument missing", missing),
            ("surplus positional arguments", surplus),
        ):
            if name == "InverseOptions" and build is missing:
                continue  # every argument has a default
            out.append(Probe(name, "(signature)", defect, build))
    return out


def _semantic_probes() -> list[Probe]:
    """Bad values that are well-typed: the checks of meaning, entry by entry."""
    ents = _entries()

    def on(entry: str, arg: str, defect: str, make: Callable[[Rng, dict], Any]) -> Probe:
        valid, fn, _ = ents[entry]

        def build(r: Rng) -> Thunk:
            kw = valid(r)
            kw.update(make(r, kw))
            return _call(fn, kw)

        return Probe(entry, arg, defect, build)

    def coupled(r: Rng) -> np.ndarray:
        return r.standard_normal((6, N))

    out = [
        on(
            "joint_limit_activation",
            "q_min/q_max",
            "swapped range",
            lambda r, kw: {"q_min": 1.0, "q_max": -1.0},
        ),
        on(
            "joint_limit_activation",
            "q_min/q_max",
            "empty range",
            lambda r, kw: {"q_min": 0.5, "q_max": 0.5},
        ),
        on("joint_limit_activation", "q_min", "-inf (no range)", lambda r, kw: {"q_min": -np.inf}),
        on("joint_limit_activation", "beta", "band wider than 1", lambda r, kw: {"beta": 1.5}),
        on(
            "continuous_inverse",
            "h/max_subsets",
            "2^6 subsets > max_subsets 16",
            lambda r, kw: {"J": coupled(r), "h": np.full(6, 0.5), "max_subsets": 16},
        ),
    ]
    for entry in ("bound_activations", "Inequality"):
        out += [
            on(
                entry,
                "lower/upper",
                "swapped bounds",
                lambda r, kw: {"lower": 1.0, "upper": -np.ones(M)},
            ),
            on(
                entry,
                "lower",
                "+inf (a bound nothing meets)",
                lambda r, kw: {"lower": np.inf, "upper": np.inf},
            ),
            on(
                entry,
                "upper",
                "-inf (a bound nothing meets)",
                lambda r, kw: {"lower": -np.inf, "upper": -np.inf},
            ),
            on(entry, "buffer", "band wider than half the range", lambda r, kw: {"buffer": 1.5}),
            on(entry, "buffer", "+inf band", lambda r, kw: {"buffer": np.inf}),
            on(entry, "buffer", "zero band", lambda r, kw: {"buffer": 0.0}),
            on(entry, "buffer", "negative band", lambda r, kw: {"buffer": -0.1}),
        ]
    for entry in ("Task", "Inequality"):
        out += [
            on(entry, "J", "zero rows", lambda r, kw: {"J": np.zeros((0, N)), **_zero_rows(kw)}),
            on(entry, "J", "zero columns", lambda r, kw: {"J": np.zeros((M, 0))}),
        ]
    for entry, n in (("continuous_inverse_left", M), ("continuous_inverse_right", N)):
        out += _w_probes(on, entry, n)
    return out


def _w_probes(on: Callable[..., Probe], entry: str, n: int) -> list[Probe]:
    """Activation matrices W (n, n) that are not symmetric with eigenvalues in [0, 1]."""
    half = np.full(n - 1, 0.5)
    return [
        on(
            entry,
            "W",
            "asymmetric",
            lambda r, kw: {"W": np.eye(n) + np.triu(np.full((n, n), 0.3), 1)},
        ),
        on(entry, "W", "diagonal eigenvalue 1.3", lambda r, kw: {"W": np.diag(np.r_[1.3, half])}),
        on(entry, "W", "diagonal eigenvalue -0.2", lambda r, kw: {"W": np.diag(np.r_[-0.2, half])}),
        on(
            entry, "W", "rotated eigenvalue 1.3", lambda r, kw: {"W": W_rot(r, n, np.r_[1.3, half])}
        ),
        on(
            entry,
            "W",
            "rotated eigenvalue -0.2",
            lambda r, kw: {"W": W_rot(r, n, np.r_[-0.2, half])},
        ),
        on(entry, "W", "not square", lambda r, kw: {"W": np.eye(n)[:, :-1]}),
    ]


def W_rot(r: Rng, n: int, d: np.ndarray) -> np.ndarray:
    """A symmetric matrix with eigenvalues ``d`` in a random eigenbasis."""
    Q, _ = np.linalg.qr(r.standard_normal((n, n)))
    return (Q * d) @ Q.T


def _zero_rows(kw: dict[str, Any]) -> dict[str, Any]:
    """The other sized arguments with zero entries too (so that only ``J`` is at fault)."""
    return {k: np.zeros(0) for k in ("ref", "activation", "value", "velocity", "drift") if k in kw}


# ------------------------------------------------------------------ solvers


def _qp(name: str) -> bool:
    return name.startswith(("hqp-", "wqp-"))


Build = Callable[[Rng], Thunk]


def _make(name: Any, **options: Any) -> Build:
    """The call ``make_solver(name, **options)``."""
    return lambda r: lambda: contopt.make_solver(name, **options)


def _make_and_solve(name: Any, **options: Any) -> Build:
    """``make_solver(name, **options)``, then a velocity solve of a valid stack."""

    def build(r: Rng) -> Thunk:
        tasks = _stack(r)
        return lambda: contopt.make_solver(name, **options).solve_velocity(tasks)

    return build


def _velocity(tasks: Callable[[Rng], Any], solver: Any) -> Build:
    """``solve_velocity(tasks(rng), solver)``."""

    def build(r: Rng) -> Thunk:
        t = tasks(r)
        return lambda: contopt.solve_velocity(t, solver)

    return build


def _torque(
    tasks: Callable[[Rng], Any],
    solver: Any,
    inertia: Callable[[Rng], Any] | None = None,
    bias: Callable[[Rng], Any] | None = None,
) -> Build:
    """``solve_torque(tasks(rng), inertia(rng), solver=solver, bias=bias(rng))``."""

    def build(r: Rng) -> Thunk:
        t = tasks(r)
        A = _spd(r) if inertia is None else inertia(r)
        b = None if bias is None else bias(r)
        return lambda: contopt.solve_torque(t, A, solver=solver, bias=b)

    return build


def _solver_probes(names: list[str]) -> list[Probe]:
    out: list[Probe] = []
    for bad in ("hqp-nope", "", "PINV", "hqp-*", 3, None, ["pinv"]):
        out.append(Probe("make_solver", "name", f"unknown solver {bad!r}", _make(bad)))
        out.append(
            Probe("solve_velocity", "solver", f"unknown solver {bad!r}", _velocity(_stack, bad))
        )
    for name in names:
        out += _option_probes(name)
        out += _stack_probes(name)
        out += _prepared_probes(name)
    return out


def _option_probes(name: str) -> list[Probe]:
    """Unknown options and bad option values of the solver ``name``."""
    out = [
        Probe(
            "make_solver",
            "options",
            f"{name}: unknown option foo=1, then a solve",
            _make_and_solve(name, foo=1),
        ),
        Probe("make_solver", "-", f"{name}: well-formed (control)", _make(name), True),
    ]

    def p(arg: str, defect: str, **options: Any) -> None:
        out.append(Probe("make_solver", arg, f"{name}: {defect}", _make(name, **options)))

    if not _qp(name):
        for opt in ("fast", None, {"rcond": 1e-10}):
            p("options", f"options={opt!r}", options=opt)
        for flag in ("yes", 1, None):  # flags are bools, not truthy values
            p("check", f"check={flag!r}", check=flag)
            p("keep_projectors", f"keep_projectors={flag!r}", keep_projectors=flag)
        return out
    for tol in (float("nan"), -1.0, 0.0, float("inf"), "1e-6"):
        p("tolerance", f"tolerance {tol!r}", tolerance=tol)
    key = qp_backends.get(name.split("-", 1)[1]).probe_setting  # a numeric setting, as NaN
    p(key, f"backend setting {key}=NaN", **{key: float("nan")})
    if name.startswith("hqp-"):
        p("rcond", "rcond NaN", rcond=float("nan"))
        p("margin", "margin -1", margin=-1.0)
        for flag in ("yes", 1, None):
            p("refine", f"refine={flag!r}", refine=flag)
    else:
        for lr in (0.0, float("nan"), -1e-4):
            p("level_ratio", f"level_ratio {lr!r}", level_ratio=lr)
        p("damping", "damping -1", damping=-1.0)
    return out


def _stacks(r: Rng) -> dict[str, Any]:
    """Malformed stacks, by defect."""
    s = _stack(r)
    narrow = Task(r.standard_normal((2, N - 1)), r.standard_normal(2))
    return {
        "empty list": [],
        "None": None,
        "a bare array": np.eye(N),
        "a string": "posture",
        "a dict entry": [s[0], {"J": np.eye(N), "ref": np.zeros(N)}],
        "a None entry": [s[0], None, s[2]],
        "an empty level": [s[0], [], s[2]],
        "a generator": (t for t in s),
        "nested list inside a level": [s[0], [s[1], [s[2]]]],
        "columns differ between levels": [s[0], narrow, s[2]],
        "columns differ within a level": [s[0], [s[1], narrow], s[2]],
    }


def _defective(defect: str) -> Callable[[Rng], Any]:
    return lambda r: _stacks(r)[defect]


def _singular(r: Rng) -> np.ndarray:
    B = r.standard_normal((N, N - 1))
    return B @ B.T


def _indefinite(r: Rng) -> np.ndarray:
    A = _spd(r)
    return A - 2.0 * np.linalg.eigvalsh(A).max() * np.outer(np.eye(N)[0], np.eye(N)[0])


#: Bad inertia matrices, by defect.
INERTIA: dict[str, Callable[[Rng], Any]] = {
    "indefinite": _indefinite,
    "singular (rank n-1)": _singular,
    "zero": lambda r: np.zeros((N, N)),
    "asymmetric": lambda r: _spd(r) + np.triu(np.ones((N, N)), 1),
    "NaN entry": lambda r: _with(np.nan)(_spd(r), r),
    "+inf entry": lambda r: _with(np.inf)(_spd(r), r),
    "huge entry (1e305)": lambda r: 1e305 * _spd(r),
    "wrong size": lambda r: _spd(r, N + 1),
    "1-D": lambda r: np.diag(_spd(r)),
    "numeric strings": lambda r: _spd(r).astype(str),
    "complex": lambda r: _spd(r) * (1 + 0j) + 1j * np.eye(N),
    "None": lambda r: None,
}


def _even_pivots(condition: float) -> Callable[[Rng], np.ndarray]:
    """An inertia of the given condition number whose Cholesky pivots do not spread
    (``Q diag Q^T``, Q a random rotation): the pivots' spread is no estimate of it."""

    def make(r: Rng) -> np.ndarray:
        Q, _ = np.linalg.qr(r.standard_normal((N, N)))
        A = (Q * np.geomspace(1.0, 1.0 / condition, N)) @ Q.T
        return 0.5 * (A + A.T)

    return make


INERTIA["condition 1e15, even pivots"] = _even_pivots(1e15)
INERTIA["condition 1e18, even pivots"] = _even_pivots(1e18)

#: Bad bias vectors, by defect.
BIAS: dict[str, Callable[[Rng], Any]] = {
    "NaN entry": lambda r: _with(np.nan)(np.ones(N), r),
    "wrong size": lambda r: np.ones(N + 1),
    "complex": lambda r: np.ones(N) + 1j,
    "numeric strings": lambda r: np.ones(N).astype(str),
}


#: Bad ``PreparedStack.update`` calls on :func:`_stack`'s prepared form, by defect:
#: ``(index, keyword arguments)``.
UPDATES: dict[str, Callable[[Rng], tuple[Any, dict[str, Any]]]] = {
    "complex J": lambda r: (1, {"J": r.standard_normal((3, N)) + 1j}),
    "numeric strings": lambda r: (1, {"ref": ["1", "2", "3"]}),
    "object array": lambda r: (1, {"ref": np.array([1.0, 2.0, None], dtype=object)}),
    "huge ref (1e305)": lambda r: (1, {"ref": np.full(3, 1e305)}),
    "NaN value": lambda r: (0, {"value": np.full(N, np.nan)}),
    "velocity on an inequality prepared without one": lambda r: (0, {"velocity": np.zeros(N)}),
    "activation above 1": lambda r: (1, {"activation": np.full(3, 1.2)}),
    "index True": lambda r: (True, {"ref": np.zeros(3)}),
    "index out of range": lambda r: (5, {"ref": np.zeros(3)}),
    "wrong shape": lambda r: (1, {"J": np.ones((3, N + 1))}),
}
#: Values written in place into an array after it was given to ``update``, by defect:
#: ``(attribute of the task of level 1, value)``.
IN_PLACE: dict[str, tuple[str, float]] = {
    "NaN activation": ("activation", np.nan),
    "activation 1.7": ("activation", 1.7),
    "activation -0.5": ("activation", -0.5),
    "+inf ref": ("ref", np.inf),
}


def _prepared_update(name: str, defect: str) -> Build:
    def build(r: Rng) -> Thunk:
        prepared = contopt.PreparedStack(_stack(r))
        index, kwargs = UPDATES[defect](r)

        def call() -> Any:
            prepared.update(index, **kwargs)
            return contopt.make_solver(name).solve_velocity(prepared)

        return call

    return build


def _prepared_in_place(name: str, where: str, value: float) -> Build:
    def build(r: Rng) -> Thunk:
        stack = _stack(r)
        stack[1] = Task(stack[1].J, stack[1].ref, np.full(3, 0.5), name="task")
        prepared = contopt.PreparedStack(stack)
        arr = np.array(getattr(stack[1], where))

        def call() -> Any:
            solver = contopt.make_solver(name)
            prepared.update(1, **{where: arr})
            arr[0] = value
            return solver.solve_velocity(prepared)

        return call

    return build


def _prepared_probes(name: str) -> list[Probe]:
    """Bad updates of a prepared stack, and arrays written in place after an update,
    solved by ``name``; a well-formed update as the control."""
    out = [
        Probe("PreparedStack.update", "-", f"{name}: {d}", _prepared_update(name, d))
        for d in UPDATES
    ]
    out += [
        Probe("PreparedStack.update", "in place", f"{name}: {d}", _prepared_in_place(name, *wv))
        for d, wv in IN_PLACE.items()
    ]

    def control(r: Rng) -> Thunk:
        prepared = contopt.PreparedStack(_stack(r))
        ref = r.standard_normal(3)
        return lambda: (
            prepared.update(1, ref=ref),
            contopt.make_solver(name).solve_velocity(prepared),
        )[1]

    out.append(Probe("PreparedStack.update", "-", f"{name}: well-formed (control)", control, True))
    return out


def _stack_probes(name: str) -> list[Probe]:
    """Malformed stacks, inertias and biases given to the solver ``name``."""
    out: list[Probe] = []
    for defect in _stacks(np.random.default_rng(0)):
        label = f"{name}: {defect}"
        out.append(Probe("solve_velocity", "tasks", label, _velocity(_defective(defect), name)))
        out.append(Probe("solve_torque", "tasks", label, _torque(_defective(defect), name)))
    control = f"{name}: well-formed (control)"
    out.append(Probe("solve_velocity", "-", control, _velocity(_stack, name), True))
    randn = lambda r: r.standard_normal(N)  # noqa: E731
    out.append(Probe("solve_torque", "-", control, _torque(_stack, name, bias=randn), True))
    for defect, make_A in INERTIA.items():
        out.append(
            Probe("solve_torque", "inertia", f"{name}: {defect}", _torque(_stack, name, make_A))
        )
    for defect, make_b in BIAS.items():
        out.append(
            Probe("solve_torque", "bias", f"{name}: {defect}", _torque(_stack, name, bias=make_b))
        )
    return out


@lru_cache(maxsize=4)
def catalogue(solvers: tuple[str, ...] | None = None) -> tuple[Probe, ...]:
    """Every probe, in a fixed order (``solvers``: default every registered solver)."""
    names = list(solvers) if solvers is not None else contopt.available_solvers()
    out: list[Probe] = []
    for name, entry in _entries().items():
        out += _argument_probes(name, entry)
    out += _semantic_probes()
    out += _signature_probes()
    out += _solver_probes(names)
    out += [Probe(*row) for row in adapter_rows()]
    return tuple(out)


# ------------------------------------------------------------------ running one case


def classify(thunk: Thunk) -> dict[str, Any]:
    """Run ``thunk`` and say what it did: ``contopt`` error, ``foreign`` exception or
    ``answer``. Warnings are silenced (an answer with a warning is still an answer)."""
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            out = thunk()
    except contopt.ContoptError as exc:
        return {"outcome": "contopt", "error": type(exc).__name__, "message": str(exc)[:300]}
    except (KeyboardInterrupt, SystemExit):
        raise
    except BaseException as exc:  # noqa: BLE001  (what the campaign is looking for)
        tb = traceback.extract_tb(exc.__traceback__)
        where = f"{tb[-1].filename.rsplit('/', 2)[-1]}:{tb[-1].lineno}" if tb else "?"
        return {
            "outcome": "foreign",
            "error": type(exc).__name__,
            "message": str(exc)[:300],
            "where": where,
        }
    return {"outcome": "answer", "error": None, "message": type(out).__name__}


def case_order(seed: int, n_probes: int) -> np.ndarray:
    """The probe index of each case: a seeded permutation, repeated as needed."""
    return np.random.default_rng(seed).permutation(n_probes)


def run_case(spec: tuple[int, int, tuple[str, ...] | None]) -> dict[str, Any]:
    """Case function of the pool: ``(seed, index, solvers)`` -> what the call did."""
    seed, index, solvers = spec
    probes = catalogue(solvers)
    probe = probes[int(case_order(seed, len(probes))[index % len(probes)])]
    rng = np.random.default_rng([seed, index])
    try:
        thunk = probe.build(rng)
    except Exception as exc:  # noqa: BLE001  (a bug of the catalogue, reported as such)
        return {"probe": _probe_dict(probe), "outcome": "probe-error", "error": repr(exc)}
    return {"probe": _probe_dict(probe), **classify(thunk)}


def _probe_dict(p: Probe) -> dict[str, Any]:
    return {"entry": p.entry, "argument": p.argument, "defect": p.defect, "control": p.control}
