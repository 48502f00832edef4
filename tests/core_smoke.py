"""Smoke test of a core install of contopt (``pip install contopt``: numpy and scipy only).

Run it with plain Python, no pytest::

    python tests/core_smoke.py            # where contopt is installed without extras
    python tests/core_smoke.py --block    # anywhere: the optional packages are hidden first

``.ci/run`` runs the first form in ``.venv-core`` (``pip install .``);
``tests/test_core_install.py`` runs the second inside the dev environment. ``--block``
installs a :data:`sys.meta_path` finder that makes every optional package
(:data:`OPTIONAL`) unimportable and makes ``importlib.util.find_spec`` report it absent,
which is how contopt looks for a QP backend without importing it. Without ``--block``
the script refuses to run when an optional package is installed.

It checks, in order: the operators; ``make_solver("continuous" / "pinv")`` and
``solve_velocity`` / ``solve_torque`` on a small stack; that only those two solvers are
available and that every ``hqp-*`` / ``wqp-*`` raises ``SolverNotAvailable`` naming its
extra; that all this imported nothing beyond the standard library, numpy and scipy
(and, with ``--block``, did not even try to import an optional package); and that
``contopt run | report | bench | verify`` end with one line on stderr naming their extra
and exit status 2. It prints one line per check and exits 0, or 1 at the first failure.
"""

from __future__ import annotations

import contextlib
import importlib.abc
import importlib.util
import io
import subprocess
import sys
import sysconfig
import tempfile
import traceback
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

#: The optional dependencies of contopt (every distribution of an extra of
#: ``pyproject.toml`` but ``dev``), as ``distribution: top-level module``.
#: ``tests/test_extras.py`` checks that this table covers the extras.
OPTIONAL: dict[str, str] = {
    "mujoco": "mujoco",
    "pin": "pinocchio",
    "tomli": "tomli",
    "hypothesis": "hypothesis",
    "matplotlib": "matplotlib",
    "qpsolvers": "qpsolvers",
    "proxsuite": "proxsuite",
    "osqp": "osqp",
    "daqp": "daqp",
    "quadprog": "quadprog",
    "piqp": "piqp",
    "clarabel": "clarabel",
    "highspy": "highspy",
    "scs": "scs",
    "cvxpy": "cvxpy",
    "qpalm": "qpalm",
    "numba": "numba",
    "pin-pink": "pink",
    "mink": "mink",
    # a data package (URDF files under its cmeel prefix, found with importlib.metadata):
    # no module of that name exists, the entry keeps the tables complete
    "example-robot-data": "example_robot_data",
    "dask": "dask",
    "distributed": "distributed",
    "pyarrow": "pyarrow",
}

#: Distributions a core install may import.
CORE = frozenset({"numpy", "scipy", "contopt"})

#: Packages that numpy or scipy themselves import when they are installed (not contopt):
#: scipy's array_api_compat imports numpy.f2py, whose crackfortran imports
#: charset_normalizer if present (the docs extra's requests brings it).
INDIRECT = frozenset({"charset-normalizer"})

#: Each command, a command line for it and the extra its error must name.
COMMANDS: dict[str, tuple[list[str], str]] = {
    "run": (["run", "joint-limits", "--duration", "0.01"], "sim"),
    "report": (["report", "--quick"], "report"),
    "bench": (["bench", "inverse"], "bench"),
    "verify": (["verify"], "verify"),
    "figure": (["figure", "list"], "report"),
    "sweep": (["sweep", "sweep.toml"], "sweep"),
}


class Blocker(importlib.abc.MetaPathFinder):
    """Makes the optional packages unimportable, and records every attempt to import one
    (a look-up with ``importlib.util.find_spec`` is no attempt)."""

    def __init__(self, modules: Sequence[str]) -> None:
        self.modules = frozenset(modules)
        self.attempts: list[str] = []
        self._find_spec = importlib.util.find_spec

    def blocks(self, name: str) -> bool:
        return name.partition(".")[0] in self.modules

    def find_spec(self, fullname: str, path: Any = None, target: Any = None) -> None:
        if self.blocks(fullname):
            self.attempts.append(fullname)
            raise ModuleNotFoundError(
                f"No module named {fullname!r} (hidden by core_smoke.py --block)", name=fullname
            )
        return None

    def util_find_spec(self, name: str, package: str | None = None) -> Any:
        """``importlib.util.find_spec`` that reports the hidden packages absent."""
        full = importlib.util.resolve_name(name, package) if name.startswith(".") else name
        if self.blocks(full):
            return None
        return self._find_spec(name, package)

    def install(self) -> None:
        already = sorted(m for m in sys.modules if self.blocks(m))
        if already:
            raise SystemExit(f"core smoke: optional modules imported at start-up: {already}")
        sys.meta_path.insert(0, self)
        importlib.util.find_spec = self.util_find_spec  # type: ignore[assignment]


def _installed_optional() -> list[str]:
    return sorted(d for d, m in OPTIONAL.items() if importlib.util.find_spec(m) is not None)


def _check(cond: bool, what: str) -> None:
    if not cond:
        raise AssertionError(what)


def check_operators() -> str:
    import numpy as np

    import contopt

    rng = np.random.default_rng(3)
    f = contopt.transition(np.array([-1.0, 0.0, 0.5, 1.0, 2.0]), 1.0)
    _check(np.array_equal(f[[0, 1, 3, 4]], [0.0, 0.0, 1.0, 1.0]) and f[2] == 0.5, "transition")
    h = contopt.joint_limit_activation(np.array([0.0, 0.99, -2.0]), -np.ones(3), np.ones(3), 0.1)
    _check(h[0] == 0.0 and 0.0 < h[1] < 1.0 and h[2] == 1.0, f"joint_limit_activation {h}")
    J = rng.standard_normal((3, 5))
    hb = np.array([1.0, 0.0, 1.0])
    X = contopt.continuous_inverse(J, hb)
    _check(np.allclose(X, np.linalg.pinv(np.diag(hb) @ J) @ np.diag(hb)), "continuous_inverse")
    Xh = contopt.continuous_inverse(J, np.array([1.0, 0.3, 0.8]))
    _check(Xh.shape == (5, 3) and bool(np.isfinite(Xh).all()), "continuous_inverse (partial)")
    W = np.diag(hb)
    XL = contopt.continuous_inverse_left(J, W)
    _check(np.allclose(XL, np.linalg.pinv(W @ J) @ W), "continuous_inverse_left")
    Wc = np.diag([1.0, 0.0, 1.0, 1.0, 0.0])
    XR = contopt.continuous_inverse_right(J, Wc)
    _check(np.allclose(XR, Wc @ np.linalg.pinv(J @ Wc)), "continuous_inverse_right")
    P = contopt.null_space_projector(J, np.ones(3))
    _check(np.allclose(P, np.eye(5) - np.linalg.pinv(J) @ J), "null_space_projector")
    return (
        "operators: transition, joint_limit_activation, continuous_inverse[_left|_right], projector"
    )


def _stack() -> tuple[list[Any], Any, Any, Any]:
    import numpy as np

    import contopt

    n = 6
    rng = np.random.default_rng(7)
    J = rng.standard_normal((3, n))
    dx = np.array([0.1, -0.2, 0.05])
    q, q_min, q_max = np.zeros(n), -np.ones(n), np.ones(n)
    stack = [
        contopt.Inequality(np.eye(n), q, q_min, q_max, buffer=0.1, gain=10.0),
        contopt.Task(J, dx, name="task"),
        contopt.Task(np.eye(n), -q, name="posture"),
    ]
    A = np.eye(n) + 0.1 * np.ones((n, n))
    return stack, J, dx, A


def check_solvers() -> str:
    import numpy as np

    import contopt

    stack, J, dx, A = _stack()
    bias = np.linspace(0.0, 1.0, J.shape[1])
    for name in ("continuous", "pinv"):
        solver = contopt.make_solver(name)
        sol = solver.solve_velocity(stack)
        _check(sol.dq is not None and np.allclose(J @ sol.dq, dx), f"{name} solve_velocity")
        tsol = solver.solve_torque(stack, A, bias=bias)
        ok = tsol.qdd is not None and tsol.tau is not None and np.allclose(J @ tsol.qdd, dx)
        _check(ok and np.allclose(tsol.tau, A @ tsol.qdd + bias), f"{name} solve_torque")
        one = contopt.solve_velocity(stack, solver=name)
        _check(np.allclose(one.dq, sol.dq), f"contopt.solve_velocity(solver={name!r})")
        onet = contopt.solve_torque(stack, A, solver=name, bias=bias)
        _check(np.allclose(onet.tau, tsol.tau), f"contopt.solve_torque(solver={name!r})")
    return "make_solver continuous / pinv: solve_velocity, solve_torque, one-call forms"


def check_missing_backends() -> str:
    import contopt
    from contopt.solvers import backends

    _check(
        contopt.available_solvers() == ["continuous", "pinv"],
        f"available_solvers() = {contopt.available_solvers()}",
    )
    names = []
    for spec in backends.specs():
        for family in spec.families:
            name = f"{family}-{spec.name}"
            try:
                contopt.make_solver(name)
            except contopt.SolverNotAvailable as exc:
                _check(f"contopt[{spec.extra}]" in str(exc), f"{name}: {exc} names no extra")
            else:
                raise AssertionError(f"{name} was built in a core install")
            names.append(name)
    _check("hqp-daqp" in names, f"hqp-daqp is not declared: {names}")
    return f"{len(names)} QP solvers raise SolverNotAvailable naming their extra"


def check_imports(before: set[str], blocker: Blocker | None) -> str:
    from importlib.metadata import packages_distributions

    owners = packages_distributions()
    foreign = {}
    for name in sorted({m.partition(".")[0] for m in sys.modules} - before):
        dists = set(owners.get(name, ())) - CORE - INDIRECT
        if dists:
            foreign[name] = sorted(dists)
    _check(not foreign, f"the core imported {foreign}")
    optional = sorted(m for m in OPTIONAL.values() if m in sys.modules)
    _check(not optional, f"the core imported {optional}")
    if blocker is not None:
        _check(not blocker.attempts, f"the core tried to import {blocker.attempts}")
    return "imported nothing beyond the standard library, numpy and scipy"


def check_cli(block: bool) -> str:
    import contopt.cli

    with tempfile.TemporaryDirectory() as tmp:
        for command, (argv, extra) in COMMANDS.items():
            argv = [*argv, "--out", str(Path(tmp) / command)]
            err = io.StringIO()
            with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
                status = contopt.cli.main(argv)
            _expect_one_line(command, "in process", status, err.getvalue(), extra)
            # the same in a process of its own, through sys.exit
            child = [sys.executable, __file__, *(["--block"] if block else []), "--cli", *argv]
            p = subprocess.run(child, capture_output=True, text=True, timeout=120)
            _expect_one_line(command, "in a child process", p.returncode, p.stderr, extra)
        if not block:  # the console script of the installation
            script = Path(sysconfig.get_path("scripts")) / "contopt"
            argv = [*COMMANDS["run"][0], "--out", str(Path(tmp) / "script")]
            p = subprocess.run([str(script), *argv], capture_output=True, text=True, timeout=120)
            _expect_one_line("run", str(script), p.returncode, p.stderr, "sim")
    return f"contopt {' | '.join(COMMANDS)}: one line naming the extra, status 2"


def _expect_one_line(command: str, how: str, status: int, stderr: str, extra: str) -> None:
    lines = stderr.splitlines()
    ok = (
        status == 2
        and len(lines) == 1
        and lines[0].startswith(f"contopt {command}: error: this command needs ")
        and lines[0].endswith(f": pip install contopt[{extra}]")
    )
    _check(
        ok,
        f"contopt {command} ({how}): status {status}, stderr {stderr!r} "
        f"(expected one line naming contopt[{extra}] and status 2)",
    )


def main(argv: Sequence[str]) -> int:
    args = list(argv)
    block = "--block" in args
    blocker = Blocker(sorted(OPTIONAL.values())) if block else None
    if blocker is not None:
        blocker.install()
    if "--cli" in args:  # a child of check_cli: contopt's command line
        import contopt.cli

        return contopt.cli.main(args[args.index("--cli") + 1 :])
    if not block and _installed_optional():
        print(
            f"core smoke: not a core install ({', '.join(_installed_optional())} installed); "
            "run it with --block",
            file=sys.stderr,
        )
        return 2
    before = {m.partition(".")[0] for m in sys.modules}
    checks: list[Callable[[], str]] = [
        check_operators,
        check_solvers,
        check_missing_backends,
        lambda: check_imports(before, blocker),
        lambda: check_cli(block),
    ]
    import contopt

    mode = "optional packages hidden" if block else "core install"
    print(
        f"core smoke: contopt {contopt.__version__} from {Path(contopt.__file__).parent} ({mode})"
    )
    for check in checks:
        try:
            print(f"  ok  {check()}")
        except Exception:
            sys.stdout.flush()
            print("  FAILED", file=sys.stderr)
            traceback.print_exc()
            return 1
    print(f"core smoke: all {len(checks)} checks passed")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
