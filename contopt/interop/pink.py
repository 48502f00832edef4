r"""pink's tasks and limits, as pink's problem or in priority levels, solved by any
contopt solver.

pink (``pin-pink``) solves, for a ``pink.Configuration`` and a list of tasks, one QP over
the displacement :math:`\Delta q` (``pink.solve_ik``, its ``build_ik``):

.. math::

    \min_{\Delta q}\ \tfrac12\Delta q^\top H\Delta q + c^\top\Delta q
    \quad\text{s.t.}\quad G\Delta q \le h,
    \qquad v = \Delta q / dt,

    H = \delta I + \sum_i \big((W_iJ_i)^\top W_iJ_i + \mu_i I\big),\quad
    c = \sum_i (W_iJ_i)^\top W_i\,\alpha_ie_i,

for each task :math:`i` (``Task.compute_qp_objective``) its error :math:`e_i =`
``task.compute_error(configuration)`` (a frame task's is the body twist
:math:`\log(T_{0b}^{-1}T_{0t})`), its Jacobian :math:`J_i =`
``task.compute_jacobian(configuration)`` (:math:`J_{log6}` applied), :math:`W_i =
\mathrm{diag}(\text{cost})` (a scalar cost on every row, ``None`` the identity), the gain
:math:`\alpha_i`, :math:`\mu_i = \text{lm\_damping}\,\|W_i\alpha_ie_i\|^2` and the
Tikhonov ``damping`` :math:`\delta` (default 1e-12); :math:`(G, h)` stacks every limit's
``compute_qp_inequalities(configuration, dt)``: ``ConfigurationLimit``
(:math:`g(q_{min}\ominus q) \le \Delta q \le g(q_{max}\ominus q)` on the limited joints,
``config_limit_gain`` :math:`g`, default 0.5) and ``VelocityLimit``
(:math:`|\Delta q| \le dt\,v_{max}`); with ``limits=None`` pink takes the model's
``configuration_limit`` and ``velocity_limit`` (and a floating base's).

Here ``tasks`` is pink's own flat list, ``[t_1, t_2, ...]``: one level, pink's
problem above; strict priorities are asked for with a list of levels,
``[[t_1], [t_2, t_3], ...]`` (highest first, each a list of tasks sharing the level);
the contopt stack is

``[[Inequality(a, 0, -h_j, h_i, gain=1/dt) per limit],
[Task(W_i J_i, -W_i α_i e_i / dt) (+ Task(sqrt(μ_i) I, 0)) per task of the level], ...]``

the limits as one inequality level on top (a row of ``G`` and its opposite make one
two-sided row), every task from pink's own error, Jacobian, cost, gain and LM damping.
Any contopt solver solves it for the velocity :math:`v`; for ``wqp-<backend>`` on one
level its QP is pink's divided by :math:`dt^2` (its damping :math:`\delta` relative to
that level), so

``solve_ik(configuration, tasks, dt, solver="daqp", damping=δ)`` (``"daqp"`` read as
``"wqp-daqp"``) equals ``pink.solve_ik(configuration, tasks, dt, solver="daqp",
damping=δ)``

(``tests/test_interop.py``: to 1e-9 over 100 random cases on each of the PA-10, the
PUMA 560 and the UR5, about 1e-12 relative to the velocity, and to eps cond(H)
(1 + |v|) on a Panda and a UR10 of example-robot-data; an ill-conditioned QP, e.g. a
posture cost of 1e-3 at dt = 1 ms, agrees only to its conditioning, as pink's own
answer does with the optimum). The mapping, the solver names and what is not supported
(``barriers`` and ``constraints``, refused by name; tasks whose QP objective is not
pink's least squares) are described in :mod:`contopt.interop`.
"""

from __future__ import annotations

from collections.abc import Sequence
from types import ModuleType
from typing import Any

from contopt import interop as _shared
from contopt._validate import FloatArray, as_positive
from contopt.interop import LIMIT_BAND
from contopt.solution import Solution
from contopt.stack import Inequality, StackEntry, Task


def _default_limits(module: ModuleType, configuration: Any) -> list[Any]:
    """pink's limits when ``limits`` is None (``pink.solve_ik``): the model's
    configuration and velocity limits, and its floating base's when it has one."""
    model = configuration.model
    limits = [
        getattr(model, "configuration_limit", None) or module.limits.ConfigurationLimit(model),
        getattr(model, "velocity_limit", None) or module.limits.VelocityLimit(model),
    ]
    floating = getattr(model, "floating_base_velocity_limit", None)
    if floating is not None:
        limits.append(floating)
    return limits


PEER = _shared.Peer(
    name="pink",
    objective_methods=("compute_qp_objective",),
    default_limits=_default_limits,
    unsupported={
        "barriers": "a barrier adds a cost term (its safe-displacement regularisation) that "
        "contopt's stack does not have; its inequality alone can go in limits= as an object "
        "whose compute_qp_inequalities(configuration, dt) returns the barrier's (G, h)",
        "constraints": "put each such task in the top level of a list of levels solved with "
        "an hqp-* law: tasks=[[task], [t_1, t_2]], solver='hqp-daqp'",
    },
)


def build_stack(
    configuration: Any,
    tasks: Sequence[Any],
    dt: float,
    *,
    limits: Sequence[Any] | None = None,
    limit_band: float = LIMIT_BAND,
    barriers: Sequence[Any] | None = None,
    constraints: Sequence[Any] | None = None,
) -> list[list[StackEntry]]:
    """The contopt stack of pink's tasks and limits at the configuration.

    Parameters
    ----------
    configuration : pink.Configuration
        The robot's configuration (its forward kinematics up to date, as pink needs).
    tasks : list
        pink's flat list of tasks, ``[t_1, t_2, ...]``: one level, pink's problem (one
        weighted least squares); or a list of levels, ``[[t_1], [t_2, t_3], ...]``:
        strict priorities, highest first, each level a non-empty list of the tasks it
        holds. A list mixing tasks and lists is refused. Every task needs
        ``compute_error(configuration)``, ``compute_jacobian(configuration)``, ``cost``
        (None, a number or one per row, each >= 0), ``gain`` (in [0, 1]) and
        ``lm_damping`` (>= 0).
    dt : float
        Integration time step [s] (> 0): the displacement is ``v * dt``.
    limits : list of pink limits, optional
        Each with ``compute_qp_inequalities(configuration, dt)`` returning None or a
        pair ``(G, h)``; ``None`` (default): pink's defaults (the model's
        ``configuration_limit`` and ``velocity_limit``); ``[]``: none.
    limit_band : float
        Width of a limit row's activation band, in the units of its ``h`` (a
        displacement), clipped at half of the row's range; used by ``continuous`` and
        ``pinv`` only.
    barriers, constraints : None
        pink's arguments of those names are not supported: anything but None or ``[]``
        raises an :class:`~contopt.exceptions.InputError` naming the argument, saying
        "not supported" and what to use instead (a barrier's inequality as a limit; a
        constraint as the top level of an ``hqp-*`` hierarchy).

    Returns
    -------
    list of list of Task / Inequality
        The levels of the stack: the limits' inequalities (one level, absent when no
        limit has a row), then the one level of a flat ``tasks`` or one level per
        entry of a list of levels, each holding :func:`convert_task` of its tasks.

    Raises
    ------
    InputError
        ``configuration`` is not a ``pink.Configuration``; ``tasks`` is neither a
        non-empty flat list nor a list of non-empty levels; a task or limit lacks what
        is needed, has a cost, gain or LM damping out of range, refuses the
        configuration or returns malformed rows; ``dt`` or ``limit_band`` is not > 0;
        ``barriers`` or ``constraints`` given (not supported).
    MissingDependency
        pink is not installed.
    """
    return _shared.build_stack(
        PEER,
        configuration,
        tasks,
        dt,
        limits,
        limit_band,
        {"barriers": barriers, "constraints": constraints},
    )


def convert_task(task: Any, configuration: Any, dt: float) -> list[Task]:
    r"""One pink task as contopt tasks (one level's worth).

    Parameters
    ----------
    task : pink task
        With ``compute_error``, ``compute_jacobian``, ``cost``, ``gain``, ``lm_damping``.
    configuration : pink.Configuration
    dt : float
        Integration time step [s].

    Returns
    -------
    list of Task
        ``[Task(W J, -W α e / dt)]`` with :math:`W = \mathrm{diag}(\text{cost})`, and
        ``Task(sqrt(μ) I, 0)`` after it when :math:`\mu = \text{lm\_damping}\|W\alpha
        e\|^2 > 0`; ``[]`` for a task of no row.

    Raises
    ------
    InputError
        As :func:`build_stack`.
    MissingDependency
        pink is not installed.
    """
    module = PEER.load()
    _shared.check_configuration(PEER, module, configuration)
    return _shared.convert_task(PEER, module, task, configuration, as_positive(dt, "dt"), "task")


def convert_limit(
    limit: Any, configuration: Any, dt: float, *, limit_band: float = LIMIT_BAND
) -> Inequality | None:
    """One pink limit as one contopt :class:`~contopt.Inequality`.

    Parameters
    ----------
    limit : pink limit
        With ``compute_qp_inequalities(configuration, dt)`` returning ``(G, h)`` (the
        rows ``G Δq <= h``) or ``None``.
    configuration : pink.Configuration
    dt : float
        Integration time step [s].
    limit_band : float
        As in :func:`build_stack`.

    Returns
    -------
    Inequality or None
        ``Inequality(A, 0, lower, upper, gain=1/dt)`` over the rows of ``G`` (a row and
        its opposite paired into one two-sided row), so that the QP laws see exactly
        ``G v <= h / dt``; ``None`` when the limit has no row.

    Raises
    ------
    InputError
        As :func:`build_stack`.
    MissingDependency
        pink is not installed.
    """
    module = PEER.load()
    _shared.check_configuration(PEER, module, configuration)
    return _shared.convert_limit(
        PEER,
        limit,
        configuration,
        as_positive(dt, "dt"),
        as_positive(limit_band, "limit_band"),
        "limit",
    )


def solve(
    configuration: Any,
    tasks: Sequence[Any],
    dt: float,
    solver: Any = "wqp-daqp",
    *,
    limits: Sequence[Any] | None = None,
    limit_band: float = LIMIT_BAND,
    safety_break: bool = True,
    keep_stack: bool = True,
    barriers: Sequence[Any] | None = None,
    constraints: Sequence[Any] | None = None,
    **options: Any,
) -> Solution:
    """Solve pink's tasks (one weighted level, or levels in strict priority) with a
    contopt solver.

    Parameters
    ----------
    configuration, tasks, dt, limits, limit_band, barriers, constraints
        As in :func:`build_stack`.
    solver : str or StackSolver
        A solver name (``contopt.available_solvers()``: ``continuous``, ``pinv``,
        ``hqp-*``, ``wqp-*``), built with ``options`` (once per name and options,
        then kept, see ``keep_stack``), or a solver built with
        :func:`contopt.make_solver`. pink's own names
        (qpsolvers' backends: ``"daqp"``, ``"quadprog"``, ``"proxqp"``, ...) are read as
        ``"wqp-<name>"`` (pink's problem) with a flat list of tasks, and refused with a
        list of levels (the message names ``hqp-<name>`` and ``wqp-<name>``).
    safety_break : bool
        As pink's (default True): refuse a configuration outside its joint limits
        (``configuration.check_limits``).
    keep_stack : bool
        Solve on a prepared stack kept between calls (default True): the stack of the
        last calls of the same structure (the level layout, each task's kind and rows,
        which limits and which of their bounds are finite, ``dt``) takes this call's
        numbers -- rows, references, the limits' bounds that move with the
        configuration -- by :meth:`~contopt.PreparedStack.update`, with its checks, and
        is solved; the answer is that of a stack built anew (False), which costs the
        structure's checks at every call. The kept stacks are found by structure, not
        by the task objects (:class:`contopt.interop.KeptStacks`, one store per thread;
        ``contopt.interop.KEPT.clear()`` forgets them); a solver given by name is built
        once per name and options and kept the same way.
    **options
        Options of the solver named (e.g. ``damping`` for ``wqp-*``, pink's
        ``damping``); none with a built solver.

    Returns
    -------
    Solution
        contopt's solution: ``dq`` is the velocity :math:`v` (the displacement is
        ``v * dt``), with the solver's activations and info.

    Warns
    -----
    InertLevelWarning
        ``tasks`` a list of levels, a strict-priority law (``hqp-*``, ``continuous``,
        ``pinv``) and a task with ``lm_damping > 0`` in a level above others whose LM
        term takes the remaining freedom away: the levels below cannot move the answer
        (:func:`contopt.interop.warn_inert_levels`).

    Raises
    ------
    InputError
        As :func:`build_stack`; a configuration outside its limits with
        ``safety_break``; options beside a built solver.
    SolverNotAvailable
        The solver named is not installed, or is neither a contopt name nor one of
        contopt's QP backends (the message suggests the contopt names).
    InfeasibleProblem, SolverError
        As the solver raises them.
    MissingDependency
        pink is not installed.
    """
    return _shared.solve(
        PEER,
        configuration,
        tasks,
        dt,
        solver,
        limits,
        limit_band,
        safety_break,
        options,
        {"barriers": barriers, "constraints": constraints},
        stacklevel=2,
        keep=keep_stack,
    )


def solve_ik(
    configuration: Any,
    tasks: Sequence[Any],
    dt: float,
    solver: Any = "wqp-daqp",
    *,
    limits: Sequence[Any] | None = None,
    limit_band: float = LIMIT_BAND,
    safety_break: bool = True,
    keep_stack: bool = True,
    barriers: Sequence[Any] | None = None,
    constraints: Sequence[Any] | None = None,
    **options: Any,
) -> FloatArray:
    """The velocity of :func:`solve`, as ``pink.solve_ik`` returns it.

    Parameters
    ----------
    configuration, tasks, dt, solver, limits, limit_band, safety_break, keep_stack
        As in :func:`solve`. pink's call ``pink.solve_ik(configuration, tasks, dt,
        solver="daqp", damping=d)`` is the same call here, ``solve_ik(configuration,
        tasks, dt, solver="daqp", damping=d)`` (``"daqp"`` read as ``"wqp-daqp"``: the
        same flat list is one level, pink's problem); ``solve_ik(configuration,
        [[t_1], [t_2]], dt, "hqp-daqp")`` puts ``t_1`` strictly above ``t_2``.
    barriers, constraints, **options
        As in :func:`solve`.

    Returns
    -------
    ndarray, shape (nv,)
        The velocity :math:`v` in the configuration's tangent space.

    Warns
    -----
    InertLevelWarning
        As :func:`solve`.

    Raises
    ------
    InputError, SolverNotAvailable, InfeasibleProblem, SolverError, MissingDependency
        As :func:`solve`.
    """
    dq = _shared.solve(
        PEER,
        configuration,
        tasks,
        dt,
        solver,
        limits,
        limit_band,
        safety_break,
        options,
        {"barriers": barriers, "constraints": constraints},
        stacklevel=2,
        keep=keep_stack,
    ).dq
    assert dq is not None  # a velocity-level solution has its dq
    return dq
