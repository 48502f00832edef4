"""ProxQP's build: ``CONTOPT_PROXSUITE_BUILD=portable`` gives the same bits in every process.

proxsuite's AVX builds give answers whose last bits follow the heap address of their
workspace (:mod:`contopt.runtime.proxsuite_build`); the simulating commands load the
portable build. Each check runs in a fresh interpreter: the build is chosen when
proxsuite is first imported.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

pytest.importorskip("proxsuite")

from contopt.report.runs import RunSpec  # noqa: E402
from contopt.runtime import proxsuite_build  # noqa: E402

#: eight fresh QP objects on one QP: the objective's bits, one line each
_FRESH_QPS = r"""
import numpy as np
import contopt, qpsolvers  # qpsolvers imports proxsuite, as a user's code would
from contopt.runtime.proxsuite_build import loaded_build
from proxsuite import proxqp

print(loaded_build())
rng = np.random.default_rng(1)
n, neq, nin = 14, 3, 14
M = rng.standard_normal((n, n))
H, g = M @ M.T + 1e-6 * np.eye(n), rng.standard_normal(n)
A, b = rng.standard_normal((neq, n)), rng.standard_normal(neq)
C, l, u = rng.standard_normal((nin, n)), -0.3 * np.ones(nin), 0.3 * np.ones(nin)
for _ in range(8):
    qp = proxqp.dense.QP(n, neq, nin)
    qp.settings.eps_abs = qp.settings.eps_rel = 1e-9
    qp.init(H, g, A, b, C, l, u)
    qp.solve()
    x = qp.results.x
    print((0.5 * x @ H @ x + g @ x).tobytes().hex())
"""


def _python(code: str, build: str | None, **kw: object) -> subprocess.CompletedProcess[str]:
    env = {k: v for k, v in os.environ.items() if k != proxsuite_build.ENV}
    if build is not None:
        env[proxsuite_build.ENV] = build
    return subprocess.run(
        [sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=120, **kw
    )


def test_portable_build_gives_the_same_bits_in_every_process() -> None:
    outs = [_python(_FRESH_QPS, "portable") for _ in range(3)]
    for p in outs:
        assert p.returncode == 0, p.stderr
    lines = [p.stdout.split() for p in outs]
    assert all(ln[0] == "portable" for ln in lines)
    objectives = {x for ln in lines for x in ln[1:]}
    assert len(lines[0]) == 9 and len(objectives) == 1, lines


def test_unset_keeps_proxsuites_own_choice() -> None:
    p = _python(_FRESH_QPS, None)
    assert p.returncode == 0, p.stderr
    assert p.stdout.split()[0] != "portable" or not _has_avx(), p.stdout


def _has_avx() -> bool:
    probe = "from proxsuite import instructionset as i; print(i.has_AVX2() or i.has_AVX512F())"
    p = _python(probe, None)
    return p.stdout.strip() == "True"


def test_a_bad_value_names_the_variable() -> None:
    p = _python("import contopt", "fastest")
    assert p.returncode == 1
    last = p.stderr.strip().splitlines()[-1]
    assert "InputError" in last and proxsuite_build.ENV in last and "'fastest'" in last


def test_too_late_once_proxsuite_is_loaded() -> None:
    code = (
        "import proxsuite\n"
        "from contopt.runtime import proxsuite_build as b\n"
        "print(b.select_build(), b.loaded_build())"
    )
    p = _python(code, "portable")
    assert p.returncode == 0, p.stderr
    applied, build = p.stdout.split(maxsplit=1)
    assert applied == "False"
    assert build.strip() != "portable" or not _has_avx()


def test_contopt_run_uses_the_portable_build(tmp_path: Path) -> None:
    out = tmp_path / "run"
    code = (
        "import sys\nfrom contopt.cli import main\n"
        f"sys.exit(main(['run', 'exp1', '--solver', 'hqp-proxqp', '--duration', '0.02', "
        f"'--out', {str(out)!r}]))"
    )
    p = _python(code, None)
    assert p.returncode == 0, p.stderr
    meta = json.loads((out / "trace_meta.json").read_text())
    assert meta["proxsuite_build"] == "portable"


def test_a_reports_proxqp_runs_are_keyed_by_the_build(monkeypatch: pytest.MonkeyPatch) -> None:
    def key(solver: str, build: str | None) -> str:
        if build is None:
            monkeypatch.delenv(proxsuite_build.ENV, raising=False)
        else:
            monkeypatch.setenv(proxsuite_build.ENV, build)
        return RunSpec("exp1", "exp1", solver, "velocity", 1.0, 1.0, "text").key()

    assert key("hqp-proxqp", "portable") != key("hqp-proxqp", None)
    assert key("hqp-proxqp", "native") == key("hqp-proxqp", None)
    assert key("hqp-daqp", "portable") == key("hqp-daqp", None)
