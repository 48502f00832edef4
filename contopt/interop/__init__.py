r"""Adapters from the IK libraries pink and mink to contopt's stacks and solvers.

:mod:`contopt.interop.pink` takes a pink ``Configuration`` with pink tasks and limits,
:mod:`contopt.interop.mink` a mink ``Configuration`` with mink tasks and limits, in the
peer's own flat list (the peer's problem) or in priority levels, and solves them with
any contopt solver
(:func:`contopt.make_solver`: ``continuous``, ``pinv``, ``hqp-*``, ``wqp-*``). This
package holds what the two share; it imports neither peer (each adapter imports its own
on first use, and raises :class:`~contopt.exceptions.MissingDependency` without it).

The peers' problem
------------------
Both peers solve one QP over the displacement :math:`\Delta q` (``v = Δq / dt``):

.. math::

    \min_{\Delta q}\ \tfrac12 \sum_i \big(\|W_i(J_i\Delta q + \alpha_i e_i)\|^2
    + \mu_i\|\Delta q\|^2\big) + \tfrac12\,\delta\,\|\Delta q\|^2
    \quad\text{s.t.}\quad G\,\Delta q \le h,

with, for task :math:`i`, its error :math:`e_i` (``compute_error``), Jacobian
:math:`J_i` (``compute_jacobian``), :math:`W_i = \mathrm{diag}(\text{cost}_i)`, gain
:math:`\alpha_i` (``gain``), Levenberg-Marquardt term
:math:`\mu_i = \text{lm\_damping}_i\,\|W_i\alpha_ie_i\|^2`, the Tikhonov ``damping``
:math:`\delta`, and the rows :math:`(G, h)` of every limit's
``compute_qp_inequalities(configuration, dt)``.

The call shape
--------------
``tasks`` is read as the peer reads it, or as priority levels when asked for:

* a flat list of tasks, ``[t_1, t_2, ...]`` (the peer's own call): one level holding
  every task, the peer's problem above (one weighted least squares, with the peer's
  LM terms and ``damping``);
* a list of levels, ``[[t_1], [t_2, t_3], ...]`` (every entry a list or a tuple):
  strict priorities, highest first, each level the weighted least squares of its
  tasks (one level, ``[[t_1, t_2]]``, is the peer's problem again).

A list mixing tasks and lists is refused: say which is meant. (Before issue 26 a flat
list was read as one strict level per task: another problem under the peer's name.)
Each task's ``cost`` must be None, a number or one number per row, each finite and
>= 0, its ``gain`` in [0, 1] and its ``lm_damping`` finite and >= 0 (the ranges the
peers' constructors check), or an :class:`~contopt.exceptions.InputError` names the
task and the attribute (``tasks[1].cost``).

The peers' solver names are qpsolvers' backends; contopt names the law built on one.
With a flat list, a backend's name is read as ``wqp-<name>`` (the peer's problem:
``solver="daqp"`` is ``"wqp-daqp"``); with a list of levels it is refused, the message
naming ``hqp-<name>`` (strict priorities) and ``wqp-<name>`` (weighted levels); a
name contopt has no backend for (``"cvxopt"``) is refused with the list of those it has.

contopt's stack
---------------
Substituting :math:`\Delta q = v\,dt` and dividing the objective by :math:`dt^2` gives
the same minimiser in velocity units. Each peer task becomes

* ``Task(W_i J_i, -W_i α_i e_i / dt)``: the weighted rows of the peer's own error and
  Jacobian (its conventions, the body-frame error and :math:`J_{log6}` of a frame task,
  are taken over as they are), and, when :math:`\mu_i > 0`,
* ``Task(sqrt(μ_i) I, 0)`` in the same level (its LM term);

a level (the whole flat list, or one entry of a list of levels) is one contopt level
holding the tasks of its peer tasks, and all the limits form one inequality level on
top. A limit's ``compute_qp_inequalities`` must return None, ``(None, None)`` (no row)
or a pair ``(G, h)`` of finite rows, ``G`` of shape ``(p, nv)`` and ``h`` of shape
``(p,)`` (``+inf`` entries dropped); anything else is an
:class:`~contopt.exceptions.InputError` naming the limit (``limits[1]``, its class).
The rows of a limit are paired where ``G`` holds a row and its opposite (``[P; -P]``,
the layout of the peers' ``ConfigurationLimit`` and ``VelocityLimit``):
:math:`-h_j \le a\,\Delta q \le h_i` becomes
``Inequality(a, value=0, lower=-h_j, upper=h_i, gain=1/dt)``; an unpaired row keeps
``lower = -inf``. The QP laws read an inequality as
:math:`\lambda(\text{lower} - e) \le J v \le \lambda(\text{upper} - e)`, here exactly
:math:`-h_j/dt \le a v \le h_i/dt`: the peer's constraint, hard.

For ``wqp-*`` with one level (all the tasks in it) the weighted QP of
:mod:`contopt.solvers.wqp` is then

.. math::

    \min_v \sum_i \|W_iJ_iv + W_i\alpha_ie_i/dt\|^2 + \sum_i\mu_i\|v\|^2
    + \delta\|v\|^2 \quad\text{s.t.}\quad G v \le h/dt

(its level factors are normalised to 1 on the first level with task rows, and its
damping :math:`\delta` is relative to that factor): the peer's QP divided by
:math:`dt^2`, so ``make_solver("wqp-daqp", damping=δ)`` returns the velocity of the
peer's ``solve_ik(..., solver="daqp", damping=δ)`` (DAQP through qpsolvers). With more
levels, ``wqp`` weighs level :math:`k` by ``level_ratio``:sup:`k`; ``hqp-*`` solves the
levels in strict priority; ``continuous`` and ``pinv`` read each limit row as an
activated task on its slack :math:`h` (the activation rises over a band of width
``limit_band`` in the units of :math:`h`, clipped at half of the row's range
``upper - lower``): on a ``ConfigurationLimit`` of gain :math:`g` this is contopt's joint
limit ``Inequality(I, q, q_min, q_max, buffer=limit_band / g, gain=g / dt)``. A peer's
``VelocityLimit``, whose slack does not move with :math:`q` (an activated row on it
would never activate), becomes a :class:`~contopt.stack.VelocityLimit`
``(a, -h_j/dt, h_i/dt)``: the same hard rows for the QP laws, and for ``continuous`` and
``pinv`` a scaling of their command into the bounds (``Solution.info["velocity_scale"]``).

A Levenberg-Marquardt term above other levels
---------------------------------------------
A task of ``lm_damping > 0`` adds :math:`\sqrt{\mu}\,I` to its level, which makes the
level full rank (a damped least squares has one minimiser): under a strict-priority law
(``hqp-*``, ``continuous``, ``pinv``) the levels below it cannot move the answer at
all. :func:`solve` then warns, :class:`~contopt.exceptions.InertLevelWarning` naming
the task, when the tasks' own rows down to that level have a rank below ``nv`` (the
freedom the LM term takes away); set its ``lm_damping`` to 0, move it to the last
level, or solve with ``wqp-*`` (whose lower levels still weigh in).

Not supported
-------------
pink's ``barriers`` (a cost term and a barrier inequality) and both peers'
``constraints`` (hard equalities) are keyword arguments refused by name: an
:class:`~contopt.exceptions.InputError` saying they are not supported and what to use
instead (a constraint task as the top level of an ``hqp-*`` hierarchy,
``[[task], [t_1, t_2]]``; a barrier's inequality alone as a limit); None or ``[]`` adds
nothing. Also refused: tasks whose objective is not the least squares above (mink's
``KineticEnergyRegularizationTask``, a task class redefining the QP objective outside
the peer's package).
"""

from __future__ import annotations

import importlib
import threading
import warnings
from collections import OrderedDict
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from types import ModuleType
from typing import Any, cast

import numpy as np

from contopt._validate import (
    FloatArray,
    as_flag,
    as_float_array,
    as_matrix,
    as_positive,
    as_vector,
)
from contopt.exceptions import (
    ContoptError,
    InertLevelWarning,
    InputError,
    MissingDependency,
    SolverNotAvailable,
)
from contopt.interface import StackSolver
from contopt.prepared import PreparedStack
from contopt.solution import Solution
from contopt.solvers import available_solvers, make_solver, missing_solvers
from contopt.solvers import backends as qp_backends
from contopt.solvers.wqp import WqpSolver
from contopt.stack import Inequality, StackEntry, Task, VelocityLimit

#: The extra of contopt that installs the peers.
EXTRA = "interop"

#: The peers with an adapter here (a task or limit of one is refused by the other).
PEERS = ("pink", "mink")

#: Default width of a limit row's activation band, in the units of its ``h``.
LIMIT_BAND = 0.05

#: Per level, ``(label, task)`` of each of its tasks (:func:`split_levels`).
Levels = list[list[tuple[str, Any]]]


@dataclass(frozen=True)
class Peer:
    """What an adapter says about its peer library.

    Attributes
    ----------
    name : str
        Import name of the peer (``"pink"``, ``"mink"``).
    objective_methods : tuple of str
        The methods of a task that define its QP objective in the peer: a task class
        redefining one outside the peer's package is refused.
    default_limits : callable
        ``(module, configuration) -> list`` of the limits the peer applies when its
        ``limits`` argument is ``None``.
    unsupported : dict of str to str
        The peer's ``solve_ik`` arguments that are not taken over, each with what to use
        instead (said in the error, :func:`check_unsupported`).
    """

    name: str
    objective_methods: tuple[str, ...]
    default_limits: Callable[[ModuleType, Any], list[Any]]
    unsupported: dict[str, str]

    def load(self) -> ModuleType:
        """The peer's module, imported now (:class:`MissingDependency` without it)."""
        try:
            return importlib.import_module(self.name)
        except ImportError as exc:
            raise MissingDependency(f"contopt.interop.{self.name}", self.name, EXTRA) from exc


def check_configuration(peer: Peer, module: ModuleType, configuration: Any) -> int:
    """Refuse anything but the peer's ``Configuration``.

    Parameters
    ----------
    peer : Peer
    module : module
        The peer's module (:meth:`Peer.load`).
    configuration : object
        What the caller passed as the configuration.

    Returns
    -------
    int
        The dimension ``nv`` of its tangent space.

    Raises
    ------
    InputError
        ``configuration`` is not a ``<peer>.Configuration``.
    """
    if not isinstance(configuration, module.Configuration):
        raise InputError(
            "configuration",
            f"a {peer.name}.Configuration",
            f"{type(configuration).__module__}.{type(configuration).__qualname__}",
        )
    return int(configuration.model.nv)


def split_levels(peer: Peer, tasks: Any) -> tuple[Levels, bool]:
    """The caller's tasks: the peer's one weighted level, or levels in strict priority.

    Parameters
    ----------
    peer : Peer
    tasks : list
        The peer's flat list of tasks, ``[t_1, t_2, ...]`` (one level: the peer's
        problem), or a list of levels, ``[[t_1], [t_2, t_3], ...]`` (strict priorities,
        highest first; each level a non-empty list or tuple of the tasks it holds).

    Returns
    -------
    levels : list of list of (str, object)
        Per level, ``(label, task)``, the label naming the task in ``tasks``
        (``"tasks[1]"`` in a flat list, ``"tasks[1][0]"`` in a list of levels).
    prioritised : bool
        Whether ``tasks`` is a list of levels.

    Raises
    ------
    InputError
        ``tasks`` is not a non-empty list, mixes tasks and lists, or has an empty level.
    """
    expected = (
        f"{peer.name}'s flat list of tasks (one weighted level: {peer.name}'s problem) or a "
        f"list of levels, each a non-empty list of {peer.name} tasks (strict priorities, "
        "highest first)"
    )
    if not isinstance(tasks, list | tuple):
        raise InputError("tasks", expected, type(tasks).__name__)
    if len(tasks) == 0:
        raise InputError("tasks", expected, "an empty list")
    nested = [isinstance(t, list | tuple) for t in tasks]
    if not any(nested):
        return [[(f"tasks[{i}]", t) for i, t in enumerate(tasks)]], False
    if not all(nested):
        i, j = nested.index(True), nested.index(False)
        raise InputError(
            "tasks",
            expected + " (a list mixing tasks and lists is refused: say which is meant)",
            f"tasks[{i}] a {type(tasks[i]).__name__}, tasks[{j}] a {type(tasks[j]).__name__}",
        )
    out = []
    for k, level in enumerate(tasks):
        if len(level) == 0:
            raise InputError(f"tasks[{k}]", f"a level: a non-empty list of {peer.name} tasks", "[]")
        out.append([(f"tasks[{k}][{j}]", t) for j, t in enumerate(level)])
    return out, True


def _check_task(peer: Peer, task: Any, where: str) -> None:
    expected = (
        f"a {peer.name} task with compute_error(configuration), "
        "compute_jacobian(configuration), cost, gain and lm_damping"
    )
    got = f"{type(task).__module__}.{type(task).__qualname__}"
    root = type(task).__module__.split(".")[0]
    if root in PEERS and root != peer.name:
        raise InputError(where, f"a {peer.name} task", f"a {root} task, {got}")
    for method in ("compute_error", "compute_jacobian"):
        if not callable(getattr(task, method, None)):
            raise InputError(where, expected, f"{got} without {method}")
    for attr in ("cost", "gain", "lm_damping"):
        if not hasattr(task, attr):
            raise InputError(where, expected, f"{got} without {attr}")
    for cls in type(task).__mro__:
        if cls.__module__.split(".")[0] == peer.name or cls is object:
            break
        for method in peer.objective_methods:
            if method in vars(cls):
                raise InputError(
                    where,
                    f"a task whose QP objective is {peer.name}'s least squares on its "
                    "error and Jacobian",
                    f"{got}, whose class {cls.__qualname__} redefines {method}",
                )


def _cost(task: Any, m: int, where: str) -> FloatArray:
    """The diagonal of the task's weight matrix :math:`W`: ``cost`` None (ones), a number
    (on every row) or one number per row of the error, each finite and >= 0."""
    cost = task.cost
    if cost is None:
        return np.ones(m)
    name = f"{where}.cost"
    expected = f"None, a number >= 0 or {m} numbers >= 0 (one per row of the error)"
    if isinstance(cost, str | bytes | bool | np.bool_):
        raise InputError(name, expected, f"{type(cost).__name__} {cost!r}")
    c = as_float_array(cost, name, expected)  # a string or an object array refused
    kind = np.asarray(cost).dtype
    if kind == np.bool_ or c.ndim > 1:
        raise InputError(name, expected, f"an array of shape {c.shape} and dtype {kind}")
    if c.ndim == 1 and c.shape != (m,):
        raise InputError(name, expected, f"{c.size} numbers")
    w = np.array(np.broadcast_to(c, (m,)), dtype=float)
    if not np.isfinite(w).all() or (w < 0.0).any():
        raise InputError(name, expected, repr(cost))
    return w


def convert_task(
    peer: Peer, module: ModuleType, task: Any, configuration: Any, dt: float, where: str
) -> list[Task]:
    """One peer task as the contopt tasks of its level (see the package docstring).

    Parameters
    ----------
    peer : Peer
    module : module
        The peer's module.
    task : object
        The peer task: ``compute_error``, ``compute_jacobian``, ``cost``, ``gain``,
        ``lm_damping``.
    configuration : object
        The peer's configuration (checked by the caller).
    dt : float
        Integration time step [s] (> 0, checked by the caller).
    where : str
        The task's label in the caller's arguments, for the errors.

    Returns
    -------
    list of Task
        ``Task(W J, -W α e / dt)``, then ``Task(sqrt(μ) I, 0)`` when the
        Levenberg-Marquardt term μ is not zero; ``[]`` for a task of no row.

    Raises
    ------
    InputError
        A task of the other peer, without what is needed, redefining the QP objective,
        whose methods fail on the configuration or return arrays of the wrong shape, or
        whose ``cost`` (None, numbers >= 0), ``gain`` (in [0, 1]) or ``lm_damping``
        (>= 0) is out of range (the ranges of the peers' own constructors).
    """
    return convert_task_parts(peer, module, task, configuration, dt, where)[0]


def convert_task_parts(
    peer: Peer, module: ModuleType, task: Any, configuration: Any, dt: float, where: str
) -> tuple[list[Task], float]:
    r""":func:`convert_task`, with the task's Levenberg-Marquardt weight
    :math:`\mu = \text{lm\_damping}\,\|W\alpha e\|^2` (0 for a task of no row)."""
    part = task_part(peer, task, configuration, dt, where)
    if part is None:
        return [], 0.0
    return task_entries(part, int(configuration.model.nv)), part[3]


#: A peer task's numbers at a configuration (:func:`task_part`): its entries' name, the
#: weighted rows ``W J``, the reference ``-W α e / dt`` and the LM weight μ.
TaskPart = tuple[str, FloatArray, FloatArray, float]


def task_part(peer: Peer, task: Any, configuration: Any, dt: float, where: str) -> TaskPart | None:
    """The checked numbers of one peer task (None for a task of no row); see
    :func:`convert_task` for the checks and :func:`task_entries` for its entries."""
    _check_task(peer, task, where)
    nv = int(configuration.model.nv)
    gain = _number(task.gain, f"{where}.gain", 0.0, 1.0)
    lm = _number(task.lm_damping, f"{where}.lm_damping", 0.0)
    try:
        e = task.compute_error(configuration)
        J = task.compute_jacobian(configuration)
    except ContoptError:
        raise
    except Exception as exc:
        raise InputError(
            where,
            f"a {peer.name} task whose compute_error and compute_jacobian accept it",
            f"{type(exc).__name__}: {exc}",
        ) from exc
    e = as_vector(e, f"{where}.compute_error(configuration)")
    m = e.size
    if m == 0:
        return None
    J = as_matrix(J, f"{where}.compute_jacobian(configuration)")
    if J.shape != (m, nv):
        raise InputError(
            f"{where}.compute_jacobian(configuration)",
            f"shape ({m}, {nv}) (error rows, configuration.model.nv)",
            f"shape {J.shape}",
        )
    w = _cost(task, m, where)
    r = w * (-gain * e)  # the peer's weighted error (a displacement)
    return f"{where} {type(task).__name__}", w[:, None] * J, r / dt, lm * float(r @ r)


def task_entries(part: TaskPart, nv: int) -> list[Task]:
    """The contopt tasks of a :func:`task_part`: ``Task(W J, -W α e / dt)``, then
    ``Task(sqrt(μ) I, 0)`` when μ > 0."""
    name, WJ, ref, mu = part
    out = [Task(WJ, ref, name=name)]
    if mu > 0.0:
        out.append(Task(np.sqrt(mu) * np.eye(nv), np.zeros(nv), name=f"{name} LM damping"))
    return out


def _number(x: Any, name: str, low: float, high: float = np.inf) -> float:
    """A finite real number in ``[low, high]`` (a string, a bool, NaN refused)."""
    expected = (
        f"a finite number in [{low:g}, {high:g}]"
        if high < np.inf
        else f"a finite number >= {low:g}"
    )
    if isinstance(x, str | bytes | bool | np.bool_):
        raise InputError(name, expected, f"{type(x).__name__} {x!r}")
    try:
        v = float(x)
    except (TypeError, ValueError) as exc:
        raise InputError(name, expected, type(x).__name__) from exc
    if not (np.isfinite(v) and low <= v <= high):
        raise InputError(name, expected, repr(v))
    return v


def limit_rows(G: FloatArray, h: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
    """The rows ``G Δq <= h`` as ``lower <= A Δq <= upper``.

    A row and its opposite (exactly ``-row``) make one two-sided row; an unpaired row
    has ``lower = -inf``. The order is that of each row's first occurrence.

    Parameters
    ----------
    G : ndarray, shape (p, n)
    h : ndarray, shape (p,)

    Returns
    -------
    A : ndarray, shape (r, n)
    lower, upper : ndarray, shape (r,)
    """
    k = G.shape[0] // 2
    if G.shape[0] == 2 * k and np.array_equal(G[k:], -G[:k]):  # [P; -P]: the peers' layout
        return G[:k].copy(), -h[k:], h[:k].copy()
    keys = [(row + 0.0).tobytes() for row in G]  # + 0.0: -0.0 and 0.0 alike
    free: dict[bytes, list[int]] = {}
    for i, k in enumerate(keys):
        free.setdefault(k, []).append(i)
    used = np.zeros(G.shape[0], dtype=bool)
    rows, lo, up = [], [], []
    for i in range(G.shape[0]):
        if used[i]:
            continue
        used[i] = True
        free[keys[i]].remove(i)
        mirror = free.get((-G[i] + 0.0).tobytes())
        rows.append(G[i])
        up.append(h[i])
        if mirror:
            j = mirror.pop(0)
            used[j] = True
            lo.append(-h[j])
        else:
            lo.append(-np.inf)
    return np.array(rows), np.array(lo), np.array(up)


def convert_limit(
    peer: Peer, limit: Any, configuration: Any, dt: float, band: float, where: str
) -> Inequality | None:
    """One peer limit as one contopt :class:`Inequality`, from its own
    ``compute_qp_inequalities(configuration, dt)``.

    Parameters
    ----------
    peer : Peer
    limit : object
        The peer limit.
    configuration : object
        The peer's configuration (checked by the caller).
    dt : float
        Integration time step [s] (> 0).
    band : float
        Width of each row's activation band in the units of ``h`` (> 0), clipped at
        half of the row's range.
    where : str
        The limit's label in the caller's arguments, for the errors.

    Returns
    -------
    Inequality or None
        ``Inequality(A, 0, lower, upper, buffer, gain=1/dt)`` of :func:`limit_rows`
        (rows with ``h = +inf`` dropped); None when the limit has no row.

    Raises
    ------
    InputError
        A limit of the other peer, a barrier, an object without
        ``compute_qp_inequalities``, one that fails on the configuration or returns rows
        of the wrong shape or non-finite numbers.
    """
    part = limit_part(peer, limit, configuration, dt, band, where)
    return None if part is None else limit_entry(part, dt)


#: A peer limit's numbers at a configuration (:func:`limit_part`): the kind of entry
#: (:class:`~contopt.stack.Inequality` or :class:`~contopt.stack.VelocityLimit`), its
#: name, its rows ``A``, its bounds (divided by ``dt`` for a velocity limit) and bands
#: (None for a velocity limit).
LimitPart = tuple[type, str, FloatArray, FloatArray, FloatArray, FloatArray | None]


def limit_part(
    peer: Peer, limit: Any, configuration: Any, dt: float, band: float, where: str
) -> LimitPart | None:
    """The checked numbers of one peer limit (None when it has no row); see
    :func:`convert_limit` for the checks and :func:`limit_entry` for its entry."""
    got = f"{type(limit).__module__}.{type(limit).__qualname__}"
    root = type(limit).__module__.split(".")[0]
    if root in PEERS and root != peer.name:
        raise InputError(where, f"a {peer.name} limit", f"a {root} limit, {got}")
    if not callable(getattr(limit, "compute_qp_inequalities", None)):
        raise InputError(
            where, f"a {peer.name} limit with compute_qp_inequalities(configuration, dt)", got
        )
    if callable(getattr(limit, "compute_qp_objective", None)):
        raise InputError(
            where,
            f"a {peer.name} limit (inequalities only: a barrier's cost term is not taken over)",
            got,
        )
    try:
        res = limit.compute_qp_inequalities(configuration, dt)
    except ContoptError:
        raise
    except Exception as exc:
        raise InputError(
            where,
            f"a {peer.name} limit whose compute_qp_inequalities accepts the configuration",
            f"{type(exc).__name__}: {exc}",
        ) from exc
    cls = type(limit).__name__
    expected = (
        f"compute_qp_inequalities(configuration, dt) of {cls} to return None or a pair "
        f"(G, h) of the rows G dq <= h (G of shape (p, {configuration.model.nv}), h of "
        "shape (p,))"
    )
    if res is None:
        return None
    if not isinstance(res, tuple | list) or len(res) != 2:
        size = f" of {len(res)} entries" if isinstance(res, tuple | list) else ""
        raise InputError(where, expected, f"a {type(res).__name__}{size}")
    G, h = res
    if G is None and h is None:  # pink's and mink's "no inequality" (mink: inactive)
        return None
    if G is None or h is None:
        raise InputError(where, expected, f"{'G' if G is None else 'h'} None, the other not")
    nv = int(configuration.model.nv)
    G = as_matrix(G, f"{where}: G of {cls}.compute_qp_inequalities").copy()
    if G.shape[0] == 0:
        return None
    if G.shape[1] != nv:
        raise InputError(
            f"{where}: G of {cls}.compute_qp_inequalities", f"{nv} columns", str(G.shape)
        )
    h = np.array(as_float_array(h, f"{where}: h of {cls}.compute_qp_inequalities"), dtype=float)
    if h.shape != (G.shape[0],):
        raise InputError(
            f"{where}: h of {cls}.compute_qp_inequalities", f"{G.shape[0]} entries", str(h.shape)
        )
    keep = h != np.inf  # a row bounded by +inf bounds nothing
    if not keep.all():
        G, h = G[keep], h[keep]
        if G.shape[0] == 0:
            return None
    h = as_vector(h, f"{where}: h of {cls}.compute_qp_inequalities (but +inf)")
    A, lo, up = limit_rows(G, h)
    if (lo > up).any():
        i = int(np.flatnonzero(lo > up)[0])
        raise InputError(where, "rows with lower <= upper", f"[{lo[i]:g}, {up[i]:g}] at row {i}")
    if any(c.__name__ == "VelocityLimit" for c in type(limit).__mro__) and (
        (lo < 0.0).all() and (up > 0.0).all()
    ):
        return VelocityLimit, f"{where} {got}", A, lo / dt, up / dt, None
    span = up - lo
    if (span == 0).any():
        raise InputError(where, "rows with lower < upper (an Inequality has a band)", "equal")
    buffer = np.where(np.isfinite(span), np.minimum(band, 0.5 * span), band)
    return Inequality, f"{where} {got}", A, lo, up, buffer


def limit_entry(part: LimitPart, dt: float) -> Inequality:
    """The contopt entry of a :func:`limit_part`: ``Inequality(A, 0, lower, upper,
    buffer, gain=1/dt)``, or a peer's velocity limit as a
    :class:`~contopt.stack.VelocityLimit` ``(A, lower/dt, upper/dt)``."""
    cls, name, A, lo, up, buffer = part
    if cls is VelocityLimit or buffer is None:
        return VelocityLimit(A, lo, up, name=name)
    return Inequality(A, np.zeros(A.shape[0]), lo, up, buffer=buffer, gain=1.0 / dt, name=name)


def check_unsupported(peer: Peer, given: dict[str, Any]) -> None:
    """Refuse, by name, the peer's arguments that the adapter does not take over.

    Parameters
    ----------
    peer : Peer
    given : dict
        ``{argument: value}`` of the peer's arguments in :attr:`Peer.unsupported`
        (pink's ``barriers`` and ``constraints``, mink's ``constraints``).

    Raises
    ------
    InputError
        One of them is neither None nor an empty list: its message names the argument,
        says it is not supported and what to use instead.
    """
    for argument, value in given.items():
        if value is None or (isinstance(value, list | tuple) and len(value) == 0):
            continue
        if isinstance(value, list | tuple):
            kinds = sorted({type(v).__name__ for v in value})
            got = f"a {type(value).__name__} of {len(value)} ({', '.join(kinds)})"
        else:
            got = type(value).__name__
        raise InputError(
            argument,
            f"None: {peer.name}'s {argument}= is not supported by contopt.interop.{peer.name}; "
            + peer.unsupported[argument],
            got,
        )


@dataclass(frozen=True)
class Built:
    """The checked numbers of the peer's tasks and limits at a configuration, with what
    :func:`solve` checks and the structure a kept stack is found by.

    Attributes
    ----------
    limits : list of LimitPart
        The limits with a row (:func:`limit_part`): the stack's top level.
    tasks : list of list of TaskPart
        Per caller's level, its tasks with a row (:func:`task_part`).
    levels : list of list of (str, object)
        The caller's levels (:func:`split_levels`).
    prioritised : bool
        Whether the caller gave a list of levels.
    nv : int
        Dimension of the configuration's tangent space.
    dt : float
        The time step (the limits' gain is ``1 / dt``).
    """

    limits: list[LimitPart]
    tasks: list[list[TaskPart]]
    levels: Levels
    prioritised: bool
    nv: int
    dt: float

    @property
    def stack(self) -> list[list[StackEntry]]:
        """The limits' level (when a limit has a row), then one level per caller's level
        (new entries, every check of their constructors)."""
        out: list[list[StackEntry]] = []
        if self.limits:
            out.append([limit_entry(p, self.dt) for p in self.limits])
        for group in self.tasks:
            out.append([t for p in group for t in task_entries(p, self.nv)])
        return out

    @property
    def damping(self) -> list[list[tuple[str, float]]]:
        """Per caller's level, ``(label, μ)`` of each task with a Levenberg-Marquardt
        weight μ > 0."""
        out = []
        for group, parts in zip(self.levels, self.tasks, strict=True):
            by_name = {p[0]: p[3] for p in parts}
            labels = ((where, f"{where} {type(task).__name__}") for where, task in group)
            out.append([(w, by_name[n]) for w, n in labels if by_name.get(n, 0.0) > 0.0])
        return out

    @property
    def rows(self) -> list[FloatArray]:
        """Per caller's level, its weighted task rows :math:`[W_iJ_i]` stacked (LM terms
        left out)."""
        return [
            np.vstack([p[1] for p in parts]) if parts else np.zeros((0, self.nv))
            for parts in self.tasks
        ]

    def structure(self) -> tuple[Any, ...]:
        """What a kept stack must share with this problem to take its numbers
        (:class:`KeptStacks`): the level layout, each entry's kind, name and shape,
        whether a task has an LM term, which bounds of a limit are infinite, the limits'
        gain ``1 / dt`` and a velocity limit's bounds; never a number that moves with
        the configuration."""
        lim = tuple(
            (cls, name, A.shape, lo.tobytes(), up.tobytes())
            if cls is VelocityLimit
            else (cls, name, A.shape, np.isinf(lo).tobytes(), np.isinf(up).tobytes())
            for cls, name, A, lo, up, _ in self.limits
        )
        tasks = tuple(
            tuple((name, WJ.shape, mu > 0.0) for name, WJ, _, mu in group) for group in self.tasks
        )
        return (self.nv, 1.0 / self.dt, lim, tasks)


def assemble(
    peer: Peer,
    configuration: Any,
    tasks: Any,
    dt: float,
    limits: Sequence[Any] | None,
    limit_band: float,
    unsupported: dict[str, Any],
) -> Built:
    """The checked numbers of the peer's problem (see the package docstring), with the
    levels as the caller gave them; :attr:`Built.stack` is its contopt stack.

    Parameters
    ----------
    peer : Peer
    configuration, tasks, dt, limits, limit_band
        As in :func:`contopt.interop.pink.build_stack`.
    unsupported : dict
        The peer's arguments that are not taken over (:func:`check_unsupported`).

    Returns
    -------
    Built
    """
    module = peer.load()
    nv = check_configuration(peer, module, configuration)
    check_unsupported(peer, unsupported)
    dt = as_positive(dt, "dt")
    band = as_positive(limit_band, "limit_band")
    levels, prioritised = split_levels(peer, tasks)
    suffix = ""
    if limits is None:
        limits = peer.default_limits(module, configuration)
        suffix = f" ({peer.name}'s default)"
    elif not isinstance(limits, list | tuple):
        raise InputError(
            "limits",
            f"None (the defaults of {peer.name}) or a list of {peer.name} limits",
            type(limits).__name__,
        )
    top = [
        part
        for i, lim in enumerate(limits)
        if (part := limit_part(peer, lim, configuration, dt, band, f"limits[{i}]{suffix}"))
        is not None
    ]
    parts: list[list[TaskPart]] = []
    for k, group in enumerate(levels):
        level = [
            tp
            for where, task in group
            if (tp := task_part(peer, task, configuration, dt, where)) is not None
        ]
        if not level:
            label = f"tasks[{k}]" if prioritised else "tasks"
            raise InputError(label, "a level with at least one task row", "0 rows")
        parts.append(level)
    return Built(top, parts, levels, prioritised, nv, dt)


class KeptStacks:
    """The adapters' prepared stacks, kept between calls and found by the problem's
    structure (:meth:`Built.structure`), so that a control loop calling ``solve_ik``
    with the same tasks and limits at every step pays the stack's structure checks once.

    A kept stack takes every number of the new problem at each call (the rows, the
    references, the limits' bounds and bands, through
    :meth:`~contopt.PreparedStack.update` and its checks): nothing of an earlier call
    is left in it, and the answer is the one a stack built anew gives
    (``tests/test_interop.py``). Which task objects the caller passes does not matter,
    only the structure: two task lists of the same structure share a stack, each call
    writing all of its numbers. One store per thread, of at most :attr:`SIZE` stacks
    (the least recently used one is dropped).
    """

    #: Stacks kept per thread.
    SIZE = 8

    def __init__(self) -> None:
        self._local = threading.local()

    def _store(self) -> OrderedDict[Any, PreparedStack]:
        store = getattr(self._local, "store", None)
        if store is None:
            store = self._local.store = OrderedDict()
        return cast("OrderedDict[Any, PreparedStack]", store)

    def clear(self) -> None:
        """Forget this thread's kept stacks."""
        self._store().clear()

    def __len__(self) -> int:
        return len(self._store())

    def stack(self, built: Built) -> PreparedStack:
        """A prepared stack holding ``built``'s numbers: a kept one of its structure,
        updated, or a new one (every check of the entries and of
        :class:`~contopt.PreparedStack`), kept."""
        store = self._store()
        key = built.structure()
        prepared = store.get(key)
        if prepared is not None:
            try:
                _write(prepared, built)
            except InputError:
                del store[key]  # the new stack below names the entry at fault
            else:
                store.move_to_end(key)
                return prepared
        prepared = PreparedStack(cast(list[StackEntry], built.stack))  # a list per level
        store[key] = prepared
        while len(store) > self.SIZE:
            store.popitem(last=False)
        return prepared


def _write(prepared: PreparedStack, built: Built) -> None:
    """Every number of ``built`` into ``prepared`` (of the same structure)."""
    i = 0
    if built.limits:
        for k, (cls, _, A, lo, up, buffer) in enumerate(built.limits):
            if cls is VelocityLimit or buffer is None:
                prepared.update((0, k), J=A)
            else:
                prepared.update((0, k), J=A, lower=lo, upper=up, buffer=buffer)
        i = 1
    nv = built.nv
    for k, group in enumerate(built.tasks, start=i):
        j = 0
        for _, WJ, ref, mu in group:
            prepared.update((k, j), J=WJ, ref=ref)
            j += 1
            if mu > 0.0:
                prepared.update((k, j), J=np.sqrt(mu) * np.eye(nv))
                j += 1


#: The stacks kept by :func:`solve` (``contopt.interop.KEPT.clear()`` forgets them).
KEPT = KeptStacks()


def build_stack(
    peer: Peer,
    configuration: Any,
    tasks: Any,
    dt: float,
    limits: Sequence[Any] | None,
    limit_band: float,
    unsupported: dict[str, Any],
) -> list[list[StackEntry]]:
    """The contopt stack of the peer's problem (see the package docstring).

    Parameters
    ----------
    peer : Peer
    configuration, tasks, dt, limits, limit_band
        As in :func:`contopt.interop.pink.build_stack`.
    unsupported : dict
        The peer's arguments that are not taken over (:func:`check_unsupported`).

    Returns
    -------
    list of list of Task / Inequality
        The limits' level (when a limit has a row), then the caller's level(s).
    """
    return assemble(peer, configuration, tasks, dt, limits, limit_band, unsupported).stack


def _backend_names() -> list[str]:
    """The QP backends contopt declares (qpsolvers' names of the same solvers)."""
    return [spec.name for spec in qp_backends.specs()]


def solver_of(peer: Peer, solver: Any, options: dict[str, Any], prioritised: bool) -> StackSolver:
    """A contopt solver.

    Parameters
    ----------
    peer : Peer
    solver : str or StackSolver
        A registered name, built with ``options``; the peer's name of a QP backend
        (qpsolvers', e.g. ``"daqp"``), read as ``"wqp-<name>"`` (the peer's problem) for
        a flat list of tasks; or a built solver (no ``options``).
    options : dict
    prioritised : bool
        Whether the tasks are a list of levels (then a backend's bare name is refused:
        ``hqp-`` or ``wqp-`` must be said).

    Returns
    -------
    StackSolver

    Raises
    ------
    InputError
        A solver that is neither a string nor a ``StackSolver``; options beside a built
        solver.
    SolverNotAvailable
        A name that is neither a contopt solver nor one of contopt's QP backends, or a
        backend's bare name with a list of levels (the message suggests the contopt
        names); a solver whose package is not installed.
    """
    if isinstance(solver, StackSolver):
        if options:
            raise InputError(
                "options",
                "no solver options beside a built solver (give them to make_solver)",
                ", ".join(sorted(options)),
            )
        return solver
    if not isinstance(solver, str):
        raise InputError(
            "solver",
            "a solver name (contopt.available_solvers()) or a built StackSolver",
            type(solver).__name__,
        )
    key = _law_key(solver, options, prioritised)
    laws = _laws()
    law = laws.get(key) if key is not None else None
    if law is not None:
        return law
    law = _build_law(peer, solver, options, prioritised)
    if key is not None:
        laws[key] = law
        while len(laws) > KeptStacks.SIZE:
            del laws[next(iter(laws))]
    return law


_LAWS = threading.local()


def _laws() -> dict[Any, StackSolver]:
    """This thread's laws built by name (:func:`solver_of`)."""
    laws = getattr(_LAWS, "laws", None)
    if laws is None:
        laws = _LAWS.laws = {}
    return cast(dict[Any, StackSolver], laws)


def _law_key(solver: str, options: dict[str, Any], prioritised: bool) -> tuple[Any, ...] | None:
    """The key of a law built by name with ``options`` (each value's type and its repr,
    so that ``True`` and ``1`` stay apart), or None when an option is not a plain
    number, string, bool or None (the law is then built at each call)."""
    plain = (bool, int, float, str, type(None))
    if not all(type(v) in plain for v in options.values()):
        return None
    return (solver, prioritised, tuple(sorted((k, type(v), repr(v)) for k, v in options.items())))


def _build_law(peer: Peer, solver: str, options: dict[str, Any], prioritised: bool) -> StackSolver:
    """:func:`solver_of` for a name: the law built, or the refusal."""
    known = set(available_solvers()) | set(missing_solvers())
    if solver in known:
        return make_solver(solver, **options)
    weighted = f"wqp-{solver}"
    if solver in _backend_names() and weighted in known:
        if not prioritised:
            return make_solver(weighted, **options)
        strict = f"'hqp-{solver}' (strict priorities) or " if f"hqp-{solver}" in known else ""
        raise SolverNotAvailable(
            f"solver {solver!r}: {peer.name}'s name of a QP backend means {peer.name}'s "
            f"problem, one weighted level; with tasks as a list of levels, name the law: "
            f"{strict}'{weighted}' (levels weighted by level_ratio)"
        )
    here = sorted({n.split("-", 1)[1] for n in known if n.startswith("wqp-")})
    raise SolverNotAvailable(
        f"solver {solver!r} is neither a contopt solver nor one of its QP backends; "
        f"{peer.name}'s solver names are qpsolvers' backends, of which contopt has "
        f"{', '.join(here)} (as {peer.name}'s problem: 'wqp-<backend>'; in strict "
        f"priority: 'hqp-<backend>'); its other laws: 'continuous', 'pinv'"
    )


def _strict(law: StackSolver) -> bool:
    """Whether the law solves the levels in strict priority (every law but ``wqp-*``)."""
    return not isinstance(law, WqpSolver)


def warn_inert_levels(built: Built, law: StackSolver, nv: int, stacklevel: int) -> None:
    r"""Warn when a Levenberg-Marquardt term leaves no freedom to the levels below it.

    Under a strict-priority law, level :math:`k` is solved in the null space of the
    levels above; a task's term :math:`\mu\|v\|^2` (``Task(sqrt(μ) I, 0)``) makes its
    level full rank, so every level below it is solved over :math:`\{0\}` and cannot
    move the answer. That is the LM term's doing (not the tasks' own rows) when the
    weighted rows :math:`[W_iJ_i]` of the levels down to :math:`k` have a rank below
    ``nv``: then :class:`~contopt.exceptions.InertLevelWarning` names the first such task.

    Parameters
    ----------
    built : Built
    law : StackSolver
    nv : int
        Dimension of the configuration's tangent space.
    stacklevel : int
        As :func:`warnings.warn`'s, counted from the caller of this function.
    """
    if not (built.prioritised and _strict(law)) or len(built.stack) == 0:
        return
    above: list[FloatArray] = []
    for k, (damped, rows) in enumerate(zip(built.damping[:-1], built.rows[:-1], strict=True)):
        above.append(rows)
        if not damped:
            continue
        rank = int(np.linalg.matrix_rank(np.vstack(above)))
        if rank >= nv:
            return  # the tasks' own rows leave the levels below no freedom: not the LM's doing
        where, mu = damped[0]
        warnings.warn(
            InertLevelWarning(
                f"{where}: its lm_damping (mu = {mu:.3g}) makes level {k} full rank (its "
                f"rows and those above have rank {rank} < {nv} without it): under "
                f"{law.name!r}, strict priorities, the levels below it (tasks[{k + 1}:]) "
                "cannot move the answer; set lm_damping=0 on the tasks of a level with "
                "levels below, put the task in the last level, or solve with 'wqp-*'",
                argument=f"{where}.lm_damping",
                level=k,
            ),
            stacklevel=stacklevel + 1,
        )
        return


def solve(
    peer: Peer,
    configuration: Any,
    tasks: Any,
    dt: float,
    solver: Any,
    limits: Sequence[Any] | None,
    limit_band: float,
    safety_break: bool,
    options: dict[str, Any],
    unsupported: dict[str, Any],
    stacklevel: int = 1,
    keep: bool = True,
) -> Solution:
    """Check the configuration as the peer does, build the stack and solve it.

    Parameters
    ----------
    peer : Peer
    configuration, tasks, dt, solver, limits, limit_band, safety_break
        As in :func:`contopt.interop.pink.solve`.
    options : dict
        The solver's options, when it is given by name.
    unsupported : dict
        The peer's arguments that are not taken over (:func:`check_unsupported`).
    stacklevel : int
        Frames between the user's call and this function, for the warnings.
    keep : bool
        Solve on a stack kept between calls (:data:`KEPT`, found by the problem's
        structure, every number written anew: the same answer) rather than on one
        built for this call alone.

    Returns
    -------
    Solution
    """
    module = peer.load()
    nv = check_configuration(peer, module, configuration)
    check_unsupported(peer, unsupported)
    safety_break = as_flag(safety_break, "safety_break")
    _, prioritised = split_levels(peer, tasks)
    law = solver_of(peer, solver, options, prioritised)
    if safety_break:
        try:
            configuration.check_limits(safety_break=True)
        except module.exceptions.NotWithinConfigurationLimits as exc:
            raise InputError(
                "configuration",
                "a configuration within its joint limits (or safety_break=False)",
                str(exc),
            ) from exc
    built = assemble(peer, configuration, tasks, dt, limits, limit_band, unsupported)
    warn_inert_levels(built, law, nv, stacklevel + 1)
    if not keep:
        return law.solve_velocity(cast(list[StackEntry], built.stack))  # a list per level
    return law.solve_velocity(KEPT.stack(built))
