r"""The paper's claims, one row each: the metric that tests it, its threshold, a verdict
per solver.

Section VI of Mansard & Khatib (ICRA 2008) makes claims about the laws, not a ranking:
that the pseudo-inverse chatters at the entrance of the buffer and stays there (Fig. 2),
that the continuous law is smooth, uses the whole joint domain and reaches the task
(Fig. 3), that a pushed joint moves freely until another reaches its limit and then
locks (Fig. 4), that joint limits at the bottom of the stack are violated (Fig. 5), that
the pseudo-inverse is jerky at an infeasible target (Fig. 6), and that the continuous
law stops at the limit as close as possible and recovers when the target comes back
(Fig. 7), and on the PUMA that a push on joint 3 is first followed, then taken up by
the wrist, then resisted once joints 3 and 4 are in their bands (Fig. 8). :data:`CLAIMS`
turns each into a number computed from a run (its metrics and,
where needed, its trace) and a threshold; :func:`evaluate` gives, for each claim and
each run of its scenario, the value and whether the claim holds for that run, beside
what the paper says for the continuous law and the pseudo-inverse.

Thresholds on command jumps scale with the time scale of the run: a time-scaled scenario
(:meth:`~contopt.sim.scenario.Scenario.time_scaled`) divides its gains by the scale
``s``, so its velocity command is :math:`u_s(t) = u(t/s)/s` and a discontinuity of it
grows as ``1/s``; the threshold is written for ``s = 1`` and divided by ``s``. The
claims on jumps test the command's discontinuity
(:func:`contopt.sim.metrics.command_discontinuity`: a step's change minus the trend of
its neighbours), not its change per step: on a smooth ramp the change per step is
:math:`\dot u\,\delta t/s^2` for a control period :math:`\delta t`, so against a
threshold in ``1/s`` the verdict on the continuous law's steep but continuous ramps
followed the scale and the period (exp2 at 1 ms: 0.24 against 0.25 at ``s = 1``, smooth
by 3 %; 1.06 against 0.5 at ``s = 0.5``, jerky), whereas its discontinuity times ``s``
is a function of :math:`\delta t/s` alone, of order :math:`(\delta t/s)^3` (0.013 at
:math:`\delta t/s` = 1 ms, 0.092 at 2 ms), and a jump's is its size at ``s = 1`` (the
pseudo-inverse: 6.8 to 9.0 on exp2, 0.88 to 1.1 on exp1). The one-step change stays
beside the value in the table. The verdicts are the same at ``s`` = 0.5 and 1 and
control periods of 1 and 0.5 ms (``tests/test_claims_invariance.py``); they need
:math:`\delta t/s` to resolve the command's fastest smooth transient (on exp2 the
continuous law reaches 0.34, a fail, at 3.3 ms).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from contopt.report import push
from contopt.report.runs import RunRecord
from contopt.report.write import status_of
from contopt.sim.metrics import activation_switches

Trace = tuple[dict[str, np.ndarray], dict[str, Any]]
#: ``measure(metrics, trace) -> value`` (None: not measurable on this run).
Measure = Callable[[dict[str, Any], Trace | None], float | None]


@dataclass(frozen=True)
class Requirement:
    """A condition of a claim apart from its value: ``test(metrics, trace)`` is True
    when the run shows the paper's mechanism, False when not, None when the run does
    not allow the test."""

    text: str
    test: Callable[[dict[str, Any], Trace | None], bool | None]


@dataclass(frozen=True)
class Claim:
    """One claim of the paper, as a test on a run.

    Attributes
    ----------
    key : str
        Stable identifier.
    scenario : str
        The scenario (name with its overrides, before any ``damping`` variant) and
        ``level``: the runs it is tested on.
    text, figure : str
        The claim in the paper's words, and the figure it is read from.
    metric : str
        What :attr:`measure` computes, with its unit.
    threshold : float
        The claim holds when ``value >= threshold`` (``above``) or ``<=`` otherwise;
        with ``per_time_scale`` the threshold is divided by the run's time scale.
    paper : dict
        What the paper says for a law: ``{"continuous": True, "pinv": False}``.
    on_stopped : bool
        The claim is about the command's smoothness: it is tested on a run that
        diverged or whose law failed too (the others need a run that went to its end).
    divergence_holds : bool
        A divergence makes the claim hold ("jerky": a run that diverged is).
    requires : Requirement, optional
        The paper's mechanism, tested apart from the physical value: the claim holds
        when the value passes its threshold *and* the requirement is met (for instance
        "J3 and J4 in their bands"); the table shows both, so a baseline that physically
        meets the value without the mechanism is seen to.
    counterfactual : str, optional
        An override (``"limits_priority=none"``: the same run without the joint-limit
        level) under which the effect must not appear: a claim that says "because of the
        limit" holds only when the same law, on the same scenario without the limit,
        does not pass the threshold (else the effect is a coincidence of the set-up, the
        posture's spring for instance). :func:`evaluate` reads it off the report's run
        of that variant; without one the cell says so.
    optimum : bool
        The measure is divided by the constrained optimum: the smallest value of the
        hierarchical QPs' runs of the same scenario that went to their end (an exact
        lexicographic solve at each step: the QPs' answer). "As close as possible" is
        then a ratio to the best a law that keeps the limits reaches.
    time_scale_power : int
        With ``per_time_scale``, the threshold is divided by the time scale to this
        power: 1 for a velocity command (its jumps grow as ``1/s``), 2 for a torque
        (an acceleration, ``1/s^2``).
    aside : tuple of str, optional
        ``(label, metrics key)`` of a number shown beside the value and not tested (the
        command's one-step change beside its discontinuity).
    """

    key: str
    scenario: str
    level: str
    text: str
    figure: str
    metric: str
    measure: Measure
    threshold: float
    above: bool
    paper: dict[str, bool]
    per_time_scale: bool = False
    on_stopped: bool = False
    divergence_holds: bool = False
    requires: Requirement | None = None
    counterfactual: str | None = None
    optimum: bool = False
    aside: tuple[str, str] | None = None
    time_scale_power: int = 1

    @property
    def needs_trace(self) -> bool:
        """Whether :attr:`measure` reads the run's trace (not its metrics alone)."""
        return getattr(self.measure, "needs_trace", True)

    def limit(self, time_scale: float) -> float:
        if not self.per_time_scale:
            return self.threshold
        return self.threshold / time_scale**self.time_scale_power

    def condition(self, time_scale: float = 1.0) -> str:
        op = ">=" if self.above else "<="
        t = self.limit(time_scale)
        per = "" if self.time_scale_power == 1 else f"^{self.time_scale_power}"
        return f"{op} {t:.3g}" + (f" (/ time scale{per})" if self.per_time_scale else "")


# ---------------------------------------------------------------------- measures
def _metric(key: str) -> Measure:
    def measure(m: dict[str, Any], tr: Trace | None) -> float | None:
        v = m.get(key)
        return float(v) if isinstance(v, int | float) and not isinstance(v, bool) else None

    measure.needs_trace = False  # type: ignore[attr-defined]
    return measure


def _band_depth(m: dict[str, Any], tr: Trace | None) -> float | None:
    """Closest approach to a limit in units of the band: 1 at its entrance, 0 at the
    limit (min distance to a limit over the range, divided by the band's beta / 2)."""
    if tr is None or m.get("min_limit_distance") is None:
        return None
    buffer = tr[1].get("buffer")
    if not buffer:
        return None
    return float(m["min_limit_distance"]) / (0.5 * float(buffer["beta"]))


def _pushed_joint(meta: dict[str, Any]) -> int:
    """The joint the push moves: E1 on the PA-10 (the paper's 'Joint 4')."""
    names = meta["joint_names"]
    return names.index("E1") if "E1" in names else min(3, len(names) - 1)


def _yield_deg(m: dict[str, Any], tr: Trace | None) -> float | None:
    """How far the pushed joint moves in the first half of the push [deg]."""
    if tr is None or (w := push.push_window(tr)) is None:
        return None
    k0, _, half = w
    q = tr[0]["q"]
    if half >= q.shape[0]:
        return None
    j = _pushed_joint(tr[1])
    return float(np.degrees(abs(q[half, j] - q[k0, j])))


def band_entry_in_push(
    arrays: dict[str, np.ndarray], meta: dict[str, Any]
) -> tuple[str, float] | None:
    """The first constraint row to enter its band during the push, and when (the row's
    name, t [s]); None without a push or when no row enters."""
    w = push.push_window((arrays, meta))
    a = arrays.get("activations")
    if w is None or a is None or a.size == 0:
        return None
    k0, k1, _ = w
    inside = np.nan_to_num(a[k0:k1], nan=0.0) > 0.0
    hits = np.flatnonzero(inside.any(axis=1))
    if hits.size == 0:
        return None
    k = int(hits[0])
    row = int(np.flatnonzero(inside[k])[0])
    names = meta.get("row_names") or []
    name = names[row] if row < len(names) else f"row {row}"
    return name, float(arrays["t"][k0 + k])


def _band_during_push(m: dict[str, Any], tr: Trace | None) -> float | None:
    """Largest activation of a constraint row during the push (a joint in its band)."""
    if tr is None or (w := push.push_window(tr)) is None:
        return None
    k0, k1, _ = w
    a = tr[0]["activations"][k0:k1]
    return float(np.nanmax(a)) if a.size and np.isfinite(a).any() else None


def _before_return(tr: Trace) -> int | None:
    moves = tr[1]["events"]["move_target"]
    if len(moves) < 2:
        return None
    k = int(np.searchsorted(tr[0]["t"], moves[1]["at"] - 1e-9)) - 1
    return k if 0 < k < tr[0]["t"].size else None


def _switches_at_infeasible_target(m: dict[str, Any], tr: Trace | None) -> float | None:
    """Activation switches of the limit rows (a row entering or leaving its band) from
    the first move of the target to the second (to the end without one): the
    entering-leaving oscillation of Fig. 6, counted on the run's full trace."""
    if tr is None:
        return None
    moves = tr[1]["events"]["move_target"]
    t = tr[0]["t"]
    if not moves or t.size < 2:
        return None
    k0 = int(np.searchsorted(t, moves[0]["at"] - 1e-9))
    k1 = int(np.searchsorted(t, moves[1]["at"] - 1e-9)) if len(moves) > 1 else t.size
    a = tr[0]["activations"][k0:k1]
    if a.shape[0] < 2 or a.shape[1] == 0:
        return None
    return float(activation_switches(a))


def _plateau(m: dict[str, Any], tr: Trace | None) -> float | None:
    """Relative change of the main task's error over the last 20 % before the target
    returns: small when the law has stopped as close as it can."""
    if tr is None or (k := _before_return(tr)) is None or m.get("main_level") is None:
        return None
    e = tr[0]["task_error"][:, int(m["main_level"])]
    k0 = int(0.8 * k)
    return float(abs(e[k0] - e[k]) / e[k]) if e[k] > 0 else None


def _error_before_return(m: dict[str, Any], tr: Trace | None) -> float | None:
    """The main task's error just before the target returns (the law's closest approach
    to the infeasible target)."""
    if tr is None or (k := _before_return(tr)) is None or m.get("main_level") is None:
        return None
    return float(tr[0]["task_error"][k, int(m["main_level"])])


def _held_before_return(m: dict[str, Any], tr: Trace | None) -> float | None:
    """Over the last 20 % of the time before the target returns, the smallest value of
    the most active limit row's activation (the row most active over that window)."""
    if tr is None or (k := _before_return(tr)) is None:
        return None
    a = np.nan_to_num(tr[0]["activations"][int(0.8 * k) : k + 1], nan=0.0)
    if a.size == 0:
        return None
    return float(a[:, int(np.argmax(a.mean(axis=0)))].min())


def _activation_at_end(m: dict[str, Any], tr: Trace | None) -> float | None:
    """The activation of the row held while the target was infeasible (the row most
    active over the last 20 % before the return), mean over the last 10 % of the run
    over its mean over that window: below 1 when the robot moves away from that limit
    (0: out of its band); None when no row was active before the return."""
    if tr is None or (k := _before_return(tr)) is None:
        return None
    a = np.nan_to_num(tr[0]["activations"], nan=0.0)
    if a.size == 0:
        return None
    window = a[int(0.8 * k) : k + 1]
    row = int(np.argmax(window.mean(axis=0)))
    before = float(window[:, row].mean())
    if before <= 0.0:
        return None
    return float(a[int(0.9 * a.shape[0]) :, row].mean()) / before


def _returned(m: dict[str, Any], tr: Trace | None) -> float | None:
    """Final main-task error over the error just before the target returned."""
    if tr is None or (k := _before_return(tr)) is None or m.get("main_level") is None:
        return None
    e = tr[0]["task_error"][:, int(m["main_level"])]
    return float(e[-1] / e[k]) if e[k] > 0 and e.size > k + 1 else None


_BOTH = {"continuous": True, "pinv": True}
#: The claims on jumps: what they test, and the one-step change shown beside it.
_DISCONTINUITY = (
    "largest discontinuity of the command outside scheduled events (a step's change "
    "minus its neighbours' trend) [rad/s]"
)
_ONE_STEP = ("one-step change", "max_command_jump_outside_events")

#: The claims of section VI (see the module docstring).
CLAIMS: tuple[Claim, ...] = (
    Claim(
        "exp1-without-limits",
        "exp1:limits_priority=none",
        "velocity",
        "Without the joint-limit level the task is feasible but overcomes the constraint",
        "Fig. 1",
        "largest limit violation [rad]",
        _metric("max_limit_violation"),
        0.05,
        True,
        _BOTH,
    ),
    Claim(
        "exp1-chatter",
        "exp1",
        "velocity",
        "The pseudo-inverse is jerky: the entering-leaving oscillation at the buffer",
        "Fig. 2",
        "activation switches of the limit rows",
        _metric("activation_switches"),
        20.0,
        True,
        {"continuous": False, "pinv": True},
        on_stopped=True,
    ),
    Claim(
        "exp1-jumps",
        "exp1",
        "velocity",
        "The pseudo-inverse's command jumps; the continuous law is smooth",
        "Figs. 2-3",
        _DISCONTINUITY,
        _metric("max_command_discontinuity_outside_events"),
        0.25,  # s x value: continuous <= 0.002, pinv >= 0.88 (module docstring)
        True,
        {"continuous": False, "pinv": True},
        per_time_scale=True,
        on_stopped=True,
        aside=_ONE_STEP,
    ),
    Claim(
        "exp1-stuck",
        "exp1",
        "velocity",
        "The pseudo-inverse is stuck at the entrance of the buffer; the continuous law "
        "uses the whole joint domain",
        "Figs. 2-3",
        "closest approach to a limit, in band widths (1: the band's entrance)",
        _band_depth,
        0.9,
        True,
        {"continuous": False, "pinv": True},
    ),
    Claim(
        "exp1-task",
        "exp1",
        "velocity",
        "The task is performed",
        "Fig. 3",
        "final error of the visual task",
        _metric("final_task_error"),
        1e-3,
        False,
        _BOTH,
    ),
    Claim(
        "exp1-limits",
        "exp1",
        "velocity",
        "The joint limits are avoided",
        "Fig. 3",
        "largest limit violation [rad]",
        _metric("max_limit_violation"),
        1e-4,
        False,
        _BOTH,
    ),
    Claim(
        "force-free",
        "force",
        "torque",
        "Under the push, Joint 4 (E1) moves freely",
        "Fig. 4",
        "E1's motion in the first half of the push [deg]",
        _yield_deg,
        10.0,
        True,
        {"continuous": True},
    ),
    Claim(
        "force-band",
        "force",
        "torque",
        "A joint reaches its limit during the push",
        "Fig. 4",
        "largest activation of a limit row during the push",
        _band_during_push,
        0.1,
        True,
        {"continuous": True},
    ),
    Claim(
        "force-locked",
        "force",
        "torque",
        "Then Joint 4 is locked: the robot is no longer compliant while pushed",
        "Fig. 4",
        "E1's speed at the end of the push over its peak in the first half",
        push.slowdown("E1"),
        0.3,
        False,
        {"continuous": True},
        # the posture's spring alone slows E1 to 0.07-0.19 on pushes with no joint in band
        requires=Requirement(
            "a limit row in its band over the push's last fifth", push.in_band_at_end()
        ),
        counterfactual="limits_priority=none",
    ),
    Claim(
        "force-task-kept",
        "force",
        "torque",
        "During the push the task is kept",
        "Fig. 4",
        "largest visual-task error during the push",
        push.task_error_in_push,
        0.1,
        False,
        {"continuous": True},
    ),
    Claim(
        "force-band-left",
        "force",
        "torque",
        "The joint that locks the motion (S3 here, Joint 7 in the paper: see the "
        "departures) stays in its band while pushed and leaves it after",
        "Fig. 4",
        "S3's activation at the end of the run (0: out of its band)",
        push.activation_at_end("S3"),
        0.0,
        False,
        {"continuous": True},
        requires=Requirement(
            "S3 in its band over the push's last fifth", push.in_band_at_end(("S3",))
        ),
    ),
    Claim(
        "force-recovers",
        "force",
        "torque",
        "When the force is relaxed, the task is recovered",
        "Fig. 4",
        "final error of the visual task",
        _metric("final_task_error"),
        1e-3,
        False,
        {"continuous": True},
    ),
    # Fig. 8, the PUMA 560 (section VI-B): the push on the third joint
    Claim(
        "puma-free",
        "puma_force",
        "torque",
        "Joint 3 first moves freely in the direction of the force",
        "Fig. 8",
        "J3's motion in the first half of the push [deg]",
        push.free_motion("J3"),
        5.0,  # "moves freely": clearly more than a held joint (puma-resists: < 10 % speed)
        True,
        {"continuous": True},
    ),
    Claim(
        "puma-wrist",
        "puma_force",
        "torque",
        "The wrist (Joint 6) moves to compensate the motion and execute the task",
        "Fig. 8",
        "J6's motion in the first half of the push over J3's (the pushed joint's)",
        push.relative_motion("J6", pushed="J3"),
        0.25,  # a quarter of the pushed joint's motion (an absolute 5 deg sat between
        # the laws' values: continuous 6.0, hqp-daqp 4.3, pinv 1.1 deg)
        True,
        {"continuous": True},
    ),
    Claim(
        "puma-wrist-limit",
        "puma_force",
        "torque",
        "Joint 6 reaches its limit",
        "Fig. 8",
        "largest activation of J6's limit rows during the push",
        push.band_in_push("J6"),
        0.1,
        True,
        {"continuous": True},
    ),
    Claim(
        "puma-takeover",
        "puma_force",
        "torque",
        "Joint 4 can then be used instead of 6",
        "Fig. 8",
        "J4's mean speed in the push once J6 is held (h > 0.5) over its speed before "
        "(0: J6 never is)",
        push.takeover("J4", after="J6"),
        1.5,
        True,
        {"continuous": True},
    ),
    Claim(
        "puma-resists",
        "puma_force",
        "torque",
        "When both Joints 3 and 4 reach the activation buffer, the robot resists",
        "Fig. 8",
        "J3's speed at the end of the push over its peak in the first half",
        push.slowdown("J3"),
        0.3,
        False,
        {"continuous": True},
        requires=Requirement(
            "J3 and J4 in their bands over the push's last fifth",
            push.in_band_at_end(("J3", "J4")),
        ),
        counterfactual="limits_priority=none",
    ),
    Claim(
        "puma-task-kept",
        "puma_force",
        "torque",
        "The wrist keeps the task during the push",
        "Fig. 8",
        "largest visual-task error during the push",
        push.task_error_in_push,
        0.1,
        False,
        {"continuous": True},
    ),
    Claim(
        "puma-resists-after-j6",
        "puma_force",
        "torque",
        "The resistance starts when Joint 6 reaches its limit",
        "Fig. 8",
        "when J3 stops (speed under 10 % of its peak) minus when J6 is held (h > 0.5) "
        "[s] (-inf: J3 never stops or J6 is never held)",
        push.stop_after_held("J3", after="J6"),
        0.0,
        True,
        {"continuous": True},
    ),
    Claim(
        "puma-recovers",
        "puma_force",
        "torque",
        "When the force is relaxed, the task is recovered",
        "Fig. 8",
        "final error of the visual task",
        _metric("final_task_error"),
        1e-3,
        False,
        {"continuous": True},
    ),
    Claim(
        "exp2-bottom-violated",
        "exp2:limits_priority=bottom",
        "velocity",
        "With the limits under the task, the joint limits are violated",
        "Fig. 5",
        "largest limit violation [rad]",
        _metric("max_limit_violation"),
        0.1,
        True,
        _BOTH,
    ),
    Claim(
        "exp2-jerky",
        "exp2",
        "velocity",
        "At the infeasible target the pseudo-inverse is jerky (a divergence counts)",
        "Fig. 6",
        _DISCONTINUITY,
        _metric("max_command_discontinuity_outside_events"),
        0.25,  # s x value: continuous <= 0.092 at dt/s <= 2 ms, pinv >= 6.8
        True,
        {"continuous": False, "pinv": True},
        per_time_scale=True,
        on_stopped=True,
        divergence_holds=True,
        aside=_ONE_STEP,
    ),
    Claim(
        "exp2-chatter",
        "exp2",
        "velocity",
        "At the infeasible target the pseudo-inverse chatters: the entering-leaving "
        "oscillation at the limit",
        "Fig. 6",
        "activation switches of the limit rows while the target is infeasible",
        _switches_at_infeasible_target,
        20.0,
        True,
        {"continuous": False, "pinv": True},
        on_stopped=True,
    ),
    Claim(
        "exp2-stops",
        "exp2",
        "velocity",
        "The continuous law stops at the limit of the joint domain",
        "Fig. 7",
        "relative change of the task error over the last 20 % before the return",
        _plateau,
        0.05,
        False,
        {"continuous": True},
    ),
    Claim(
        "exp2-closest",
        "exp2",
        "velocity",
        "The continuous law stops as close as possible to the infeasible target",
        "Fig. 7",
        "task error before the return over the constrained optimum (the hierarchical "
        "QPs' smallest)",
        _error_before_return,
        1.05,
        False,
        {"continuous": True},
        optimum=True,
    ),
    Claim(
        "exp2-at-limit",
        "exp2",
        "velocity",
        "While the target is infeasible the joint sits at its limit",
        "Fig. 7",
        "smallest activation of the most active limit row over the last 20 % before "
        "the return (h > 0.5: held at its limit)",
        _held_before_return,
        0.5,
        True,
        {"continuous": True},
    ),
    Claim(
        "exp2-leaves-limits",
        "exp2",
        "velocity",
        "Once the target is back inside the domain, the robot moves away from its limits",
        "Fig. 7",
        "activation of the row held before the return, over the last 10 % of the run "
        "over its value before the return (0: out of its band)",
        _activation_at_end,
        0.5,
        False,
        {"continuous": True},
    ),
    Claim(
        "exp2-returns",
        "exp2",
        "velocity",
        "When the target comes back inside the domain, the robot reaches it",
        "Fig. 7",
        "final task error over the error before the return",
        _returned,
        0.02,
        False,
        {"continuous": True},
    ),
)


#: The claims of exp1 and exp2 that do not read the command, tested on the torque-level
#: runs too: the paper draws Figs. 3 and 7 with its torque-level law (31). Each twin
#: keeps its claim's measure and threshold (switch counts, band depths, task errors and
#: ratios have the same meaning at both levels); the command's jumps, in N m at torque
#: level, have claims of their own.
TORQUE_TWINS = (
    "exp1-chatter",
    "exp1-stuck",
    "exp1-task",
    "exp1-limits",
    "exp2-chatter",
    "exp2-stops",
    "exp2-closest",
    "exp2-at-limit",
    "exp2-leaves-limits",
    "exp2-returns",
)
CLAIMS = CLAIMS + tuple(
    replace(c, key=f"{c.key}-torque", level="torque") for c in CLAIMS if c.key in TORQUE_TWINS
)

#: Threshold of the torque-level jump claims [N m per control step, at time scale 1]:
#: about a tenth of the PA-10's joint torques in one millisecond. Measured at full
#: length (discontinuity): exp1 continuous and the QPs <= 0.05, pinv 32.5; force
#: continuous 0.1, pinv 133; exp2 continuous 889 (a steep torque swing at t = 2.6 s
#: that shrinks with damping: 130 at damping 0.05, 13 at 0.1), pinv 4141.
TORQUE_JUMP = 10.0
_DISCONTINUITY_NM = _DISCONTINUITY.replace("[rad/s]", "[N m]")
CLAIMS = (
    CLAIMS
    + tuple(
        replace(
            c,
            key=f"{c.key}-torque",
            level="torque",
            text=c.text.replace("command", "torque"),
            metric=_DISCONTINUITY_NM,
            threshold=TORQUE_JUMP,
            time_scale_power=2,
        )
        for c in CLAIMS
        if c.key in ("exp1-jumps", "exp2-jerky")
    )
    + (
        Claim(
            "force-jumps",
            "force",
            "torque",
            "The pseudo-inverse's torque jumps; the continuous law's is smooth",
            "Figs. 3-4",
            _DISCONTINUITY_NM,
            _metric("max_command_discontinuity_outside_events"),
            TORQUE_JUMP,
            True,
            {"continuous": False, "pinv": True},
            per_time_scale=True,
            on_stopped=True,
            aside=_ONE_STEP,
            time_scale_power=2,
        ),
    )
)


# ---------------------------------------------------------------------- evaluation
@dataclass(frozen=True)
class Verdict:
    """A claim tested on one run: its value, whether the claim's requirement (the
    paper's mechanism, :attr:`Claim.requires`) is met, and whether the claim holds
    (None: the run does not allow it, ``note`` says why)."""

    value: float | None
    holds: bool | None
    note: str = ""
    #: whether :attr:`Claim.requires` is met (None: no requirement, or not testable)
    condition: bool | None = None
    #: whether the value alone passes the threshold (None: not judged)
    meets: bool | None = None
    #: the value on the counterfactual run (:attr:`Claim.counterfactual`), and whether
    #: it passes the threshold there too (then the claim does not hold)
    counterfactual: float | None = None
    counterfactual_meets: bool | None = None
    #: a number shown beside the value, not tested (:attr:`Claim.aside`)
    aside: float | None = None


def base_name(scenario: str) -> str:
    """A report scenario's name without its ``damping`` override (``exp2:damping=0.0``
    and ``exp2`` are the same experiment)."""
    if ":" not in scenario:
        return scenario
    name, _, rest = scenario.partition(":")
    kept = [p for p in rest.split(",") if not p.startswith("damping=")]
    return f"{name}:{','.join(kept)}" if kept else name


#: Overrides that make another experiment (the claims of the scenario do not apply to
#: it; those of its own name do): the limits' place in the stack (Figs. 1 and 5).
IDENTITY_OVERRIDES = ("limits_priority",)


def _split(name: str) -> tuple[str, dict[str, str]]:
    """A report scenario's base name and its overrides, values unquoted."""
    base, _, rest = name.partition(":")
    ov = dict(p.split("=", 1) for p in rest.split(",") if "=" in p)
    return base, {k: v.strip("'\"") for k, v in ov.items()}


def applies(claim: Claim, scenario: str) -> bool:
    """Whether ``claim`` is tested on the report scenario ``scenario`` (a name with its
    overrides): the same base scenario and the same identity overrides
    (:data:`IDENTITY_OVERRIDES`); any other override (damping, a servo gain, the time
    scale, the control period) is a variant of the same experiment and keeps its
    claim rows."""

    def identity(name: str) -> tuple[str, dict[str, str]]:
        base, ov = _split(name)
        return base, {k: v for k, v in ov.items() if k in IDENTITY_OVERRIDES}

    return identity(claim.scenario) == identity(scenario)


def judge(claim: Claim, m: dict[str, Any], trace: Trace | None, time_scale: float) -> Verdict:
    """``claim`` on a run's metrics ``m`` and trace (the rules of every verdict, in the
    report and in the sweep): a run error tests nothing; a stopped run (failed,
    diverged) only the claims about smoothness, with a divergence counting where the
    claim says so; with a requirement the claim holds when the value passes and the
    requirement is met, the two shown apart."""
    if m.get("run_error"):
        return Verdict(None, None, "not run")
    aside = _metric(claim.aside[1])(m, None) if claim.aside else None
    if claim.divergence_holds and m.get("diverged"):
        return Verdict(None, True, "diverged", aside=aside)
    value = claim.measure(m, trace)
    st = status_of(m)
    note = st.split(":")[0] if st else ""
    if value is None or math.isnan(value):  # inf is a value (a measure's "never")
        return Verdict(None, None, note or "n/a", aside=aside)
    cond = claim.requires.test(m, trace) if claim.requires is not None else None
    if st and not claim.on_stopped:
        return Verdict(value, None, note, cond, aside=aside)  # a stopped run tests nothing else
    limit = claim.limit(time_scale)
    meets = bool(value >= limit if claim.above else value <= limit)
    if claim.requires is None:
        return Verdict(value, meets, note, None, meets, aside=aside)
    holds = None if cond is None else (meets and cond)
    return Verdict(value, holds, note, cond, meets, aside=aside)


def verdict(claim: Claim, rec: RunRecord, traces: dict[int, Trace | None] | None = None) -> Verdict:
    """``claim`` tested on the run ``rec`` (:func:`judge`); ``traces``: the traces read
    so far, by ``id`` of their record (each run's trace is read once for all claims)."""
    m = rec.metrics
    if m.get("run_error"):
        return Verdict(None, None, "not run")
    trace = None
    if claim.needs_trace or claim.requires is not None:
        if traces is None:
            trace = rec.load_trace()
        else:
            if id(rec) not in traces:
                traces[id(rec)] = rec.load_trace()
            trace = traces[id(rec)]
    return judge(claim, m, trace, float(m.get("time_scale") or 1.0))


@dataclass(frozen=True)
class ClaimRow:
    """One claim on one scenario variant: a verdict per solver."""

    claim: Claim
    scenario: str
    time_scale: float
    verdicts: dict[str, Verdict]


def counterfactual_of(scenario: str, override: str, names: Sequence[str]) -> str | None:
    """The report scenario among ``names`` that is ``scenario`` with ``override``
    (``"limits_priority=none"``) applied and every other override kept."""
    base, ov = _split(scenario)
    key, _, value = override.partition("=")
    want = {**ov, key: value.strip("'\"")}
    return next((n for n in names if _split(n) == (base, want)), None)


def with_counterfactual(
    claim: Claim,
    v: Verdict,
    cf: RunRecord | None,
    traces: dict[int, Trace | None] | None = None,
) -> Verdict:
    """``v`` with the claim's counterfactual run ``cf`` read: a claim that holds on its
    own run holds only when the effect does not appear without the limit (no usable
    counterfactual run: not tested, said so); a claim that fails stays failed."""
    if claim.counterfactual is None or v.holds is not True:
        return v  # a counterfactual can only make a claim fail: a fail stays a fail
    if cf is None:
        return replace(v, holds=None, note=_join(v.note, "no counterfactual run"))
    w = verdict(replace(claim, counterfactual=None, requires=None), cf, traces)
    if w.value is None or w.meets is None:
        return replace(v, holds=None, note=_join(v.note, "counterfactual run not usable"))
    holds = bool(v.holds and not w.meets)
    return replace(v, holds=holds, counterfactual=w.value, counterfactual_meets=w.meets)


def relative_to_optimum(
    claim: Claim, verdicts: dict[str, Verdict], by: dict[str, RunRecord]
) -> dict[str, Verdict]:
    """Each value over the constrained optimum (:attr:`Claim.optimum`): the smallest
    raw value among the ``hqp-*`` runs that went to their end, judged again."""
    raw = [
        v.value
        for s, v in verdicts.items()
        if s.startswith("hqp-") and v.value is not None and not status_of(by[s].metrics)
    ]
    best = min(raw) if raw else None
    out = {}
    for s, v in verdicts.items():
        if v.value is None or v.holds is None:
            out[s] = v
        elif best is None or best <= 0.0:
            out[s] = replace(v, holds=None, note=_join(v.note, "no hierarchical QP optimum"))
        else:
            ratio = v.value / best
            meets = bool(ratio >= claim.threshold if claim.above else ratio <= claim.threshold)
            out[s] = replace(v, value=ratio, holds=meets, meets=meets)
    return out


def _join(a: str, b: str) -> str:
    return f"{a}; {b}" if a else b


def evaluate(
    groups: dict[tuple[str, str], list[RunRecord]], solvers: Sequence[str]
) -> list[ClaimRow]:
    """Every claim on every scenario variant of the report that it applies to (with,
    for a claim with a counterfactual, the same law's run of the counterfactual
    variant), claim by claim. The variants are judged one at a time, each run's trace
    read once for all its claims and let go before the next variant."""
    found: dict[tuple[int, tuple[str, str]], ClaimRow] = {}
    for (scenario, level), recs in groups.items():
        traces: dict[int, Trace | None] = {}
        by = {r.spec.solver: r for r in recs}
        scale = next((float(r.metrics.get("time_scale") or 1.0) for r in recs), 1.0)
        for i, claim in enumerate(CLAIMS):
            if level != claim.level or not applies(claim, scenario):
                continue
            cf_by: dict[str, RunRecord] = {}
            if claim.counterfactual is not None:
                names = [sc for sc, lv in groups if lv == level]
                cf = counterfactual_of(scenario, claim.counterfactual, names)
                cf_by = {r.spec.solver: r for r in groups[(cf, level)]} if cf else {}
            verdicts = {
                s: with_counterfactual(claim, verdict(claim, by[s], traces), cf_by.get(s), traces)
                for s in solvers
                if s in by
            }
            if claim.optimum:
                verdicts = relative_to_optimum(claim, verdicts, by)
            found[(i, (scenario, level))] = ClaimRow(claim, scenario, scale, verdicts)
    order = {key: j for j, key in enumerate(groups)}
    return [found[k] for k in sorted(found, key=lambda k: (k[0], order[k[1]]))]


def _agrees(v: Verdict, claim: Claim, solver: str) -> bool | None:
    """Whether the verdict is the paper's for this law (None: the paper says nothing
    of the law, or the run tests nothing)."""
    expected = claim.paper.get(solver)
    if expected is None or v.holds is None:
        return None
    return v.holds == expected


def verdict_text(v: Verdict, claim: Claim, solver: str) -> str:
    """A verdict in words: the value, ``holds`` / ``fails`` / ``not tested``, then ``as
    the paper`` or ``unlike the paper`` for a law the paper speaks of, the run's status,
    and for a claim with a requirement whether the value and the mechanism pass."""
    word = {True: "holds", False: "fails", None: "not tested"}[v.holds]
    agrees = _agrees(v, claim, solver)
    if agrees is not None:
        word += ", as the paper" if agrees else ", unlike the paper"
    parts = [v.note] if v.note else []
    if claim.requires is not None and v.value is not None:
        passes = {True: "passes", False: "misses", None: "not judged"}[v.meets]
        mech = {True: "yes", False: "no", None: "n/a"}[v.condition]
        parts.append(f"value {passes}, mechanism {mech}")
    if v.counterfactual is not None and claim.counterfactual is not None:
        also = "passes too" if v.counterfactual_meets else "does not"
        parts.append(f"{claim.counterfactual}: {fmt_value(v.counterfactual)}, {also}")
    note = f" ({'; '.join(parts)})" if parts else ""
    shown = fmt_value(v.value)
    if claim.aside and v.aside is not None:
        shown = f"{shown} ({claim.aside[0]} {fmt_value(v.aside)})".lstrip()
    return f"{shown}: {word}{note}" if shown else f"{word}{note}"


def fmt_value(x: float | None) -> str:
    from contopt.report.write import fmt

    return fmt(x) if x is not None else ""


def law_summary(rows: Sequence[ClaimRow], solvers: Sequence[str]) -> Any:
    """Per solver: how many claim rows hold / fail / are not tested, and for the laws
    the paper speaks of, how many read as the paper says and how many do not."""
    from contopt.report.write import Cell, Table

    out = []
    for s in solvers:
        vs = [(r.claim, r.verdicts[s]) for r in rows if s in r.verdicts]
        if not vs:
            continue
        holds = sum(v.holds is True for _, v in vs)
        fails = sum(v.holds is False for _, v in vs)
        untested = sum(v.holds is None for _, v in vs)
        agree = [_agrees(v, c, s) for c, v in vs]
        spoken = [a for a in agree if a is not None]
        as_paper = f"{sum(spoken)} of {len(spoken)}" if spoken else "-"
        unlike = ", ".join(c.key for (c, _), a in zip(vs, agree, strict=True) if a is False)
        out.append(
            [
                Cell(f"`{s}`"),
                Cell(str(holds)),
                Cell(str(fails)),
                Cell(str(untested)),
                Cell(as_paper),
                Cell(unlike or "-"),
            ]
        )
    headers = ["solver", "holds", "fails", "not tested", "as the paper", "unlike the paper"]
    return Table(headers, out, attrs={"class": "law-summary"})


def _mechanism(c: Claim) -> str:
    parts = [c.requires.text] if c.requires is not None else []
    if c.counterfactual is not None:
        parts.append(f"and not with `{c.counterfactual}` (the same law's run)")
    return "; ".join(parts) or "-"


def claims_table(rows: Sequence[ClaimRow], solvers: Sequence[str]) -> Any:
    """The claims as a table of the report: a row per claim and scenario variant, the
    value and verdict of every solver in words (:func:`verdict_text`). A claim
    with a requirement (the paper's mechanism) has it in its own column and each cell
    says apart whether the value passes and whether the mechanism is there: a baseline
    that physically meets the value without the mechanism reads ``value passes,
    mechanism no``."""
    from contopt.report.write import Cell, Table

    out = []
    for row in rows:
        c = row.claim
        paper = ", ".join(f"{law}: {'holds' if v else 'fails'}" for law, v in c.paper.items())
        cells = [
            Cell(f"{c.text} ({c.figure})"),
            Cell(f"`{row.scenario}`"),
            Cell(f"{c.metric} {c.condition(row.time_scale)}"),
            Cell(_mechanism(c)),
            Cell(paper),
        ]
        for s in solvers:
            v = row.verdicts.get(s)
            if v is None:
                cells.append(Cell("-"))
                continue
            cells.append(Cell(verdict_text(v, c, s), bold=_agrees(v, c, s) is True))
        out.append(cells)
    headers = [
        "claim (figure)",
        "scenario",
        "metric and threshold",
        "mechanism required",
        "paper",
        *solvers,
    ]
    return Table(headers, out, attrs={"class": "claims"})
