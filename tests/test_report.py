"""``contopt report`` on a tiny configuration: files, rows, numbers, cache, a real browser.

One report is built for the module (one or two scenarios at 1/20 of their length, three
solvers and one that does not exist, no verification) and checked: every figure the
page and the Markdown reference exists, every scenario / level / solver has its row in
``metrics.csv`` (the missing solver too, with ``failed``), the numbers of the HTML and
Markdown tables are those of ``metrics.csv``, a second report reuses every run, a
report interrupted half-way leaves no ``index.html``, and headless Chromium renders the
page with every image loaded.
"""

from __future__ import annotations

import csv
import html.parser
import json
import math
import re
import shutil
import subprocess
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import contopt.report.build as report
from contopt.cli import main as cli_main
from contopt.report.runs import MAIN_KEYS
from contopt.report.write import COLUMNS
from contopt.sim.runner import list_scenarios

CHROMIUM = Path("/usr/bin/chromium")
SOLVERS = ["continuous", "pinv", "hqp-daqp", "no-such-solver"]
SCALE = 0.05


def _scenarios() -> list[str]:
    names = list_scenarios()
    return ["exp1"] + [n for n in names if n != "exp1"][:1]


@pytest.fixture(scope="module")
def built(tmp_path_factory: pytest.TempPathFactory) -> report.ReportResult:
    out = tmp_path_factory.mktemp("report") / "rep"
    return report.build_report(
        out,
        scenarios=_scenarios(),
        solvers=SOLVERS,
        levels=["velocity"],
        jobs=2,
        verify=False,
        duration_scale=SCALE,
        progress=False,
    )


def _csv(out: Path) -> list[dict[str, str]]:
    with (out / "metrics.csv").open() as fh:
        return list(csv.DictReader(fh))


class _Page(html.parser.HTMLParser):
    """The <img> sources and the summary tables (data-key / data-value cells) of a page."""

    def __init__(self) -> None:
        super().__init__()
        self.images: list[str] = []
        self.links: list[str] = []
        self.tables: list[dict[str, Any]] = []
        self._cell: dict[str, str] | None = None
        self._text = ""
        self._in_summary = False

    def handle_starttag(self, tag: str, attrs: list[tuple[str, str | None]]) -> None:
        a = {k: v or "" for k, v in attrs}
        if tag == "img":
            self.images.append(a["src"])
        elif tag == "a" and "href" in a:
            self.links.append(a["href"])
        elif tag == "table" and a.get("data-scenario"):
            self.tables.append(
                {"scenario": a["data-scenario"], "level": a["data-level"], "rows": []}
            )
            self._in_summary = True
        elif tag == "tr" and self._in_summary:
            self.tables[-1]["rows"].append({})
        elif tag == "td" and self._in_summary and "data-key" in a:
            self._cell = a
            self._text = ""

    def handle_data(self, data: str) -> None:
        if self._cell is not None:
            self._text += data

    def handle_endtag(self, tag: str) -> None:
        if tag == "td" and self._cell is not None and self.tables:
            self.tables[-1]["rows"][-1][self._cell["data-key"]] = (
                self._cell["data-value"],
                self._text.strip(),
            )
            self._cell = None
        elif tag == "table":
            self._in_summary = False


def _parse(out: Path) -> _Page:
    p = _Page()
    p.feed((out / "index.html").read_text())
    return p


def test_files_and_figures_exist(built: report.ReportResult) -> None:
    out = built.out
    for name in ("index.html", "report.md", "metrics.csv", "config.json"):
        assert (out / name).is_file(), name
    page = _parse(out)
    assert page.images, "the page shows no figure"
    for src in page.images:
        assert not src.startswith(("/", "file:", "http")), f"not a relative link: {src}"
        assert (out / src).is_file(), f"index.html refers to a missing file {src}"
    md = (out / "report.md").read_text()
    md_images = re.findall(r"!\[[^\]]*\]\(([^)]+)\)", md)
    assert sorted(md_images) == sorted(page.images)
    for src in md_images:
        assert (out / src).is_file(), src
    for link in page.links:
        if not link.startswith(("#", "http")):
            assert (out / link).exists(), f"broken link {link}"
    for sc in _scenarios():
        for kind in ("joints", "command", "task-error", "activations"):
            assert f"figures/{sc}-velocity-{kind}.png" in page.images
    assert "figures/timing.png" in page.images
    cfg = json.loads((out / "config.json").read_text())
    assert cfg["versions"]["mujoco"] and cfg["versions"]["numpy"]
    assert "[[stack]]" in cfg["scenarios"]["exp1"]["text"]
    assert set(cfg["solvers"]) == set(SOLVERS)
    assert cfg["command"].startswith("contopt report")
    assert not list(out.glob(".*staged*")) and not (out / ".render").exists()


def test_every_row_present(built: report.ReportResult) -> None:
    rows = _csv(built.out)
    header = list(rows[0])
    for k in MAIN_KEYS:
        assert k in header, k
    keys = [(r["scenario"], r["level"], r["solver"]) for r in rows]
    expected = [(sc, "velocity", s) for sc in _scenarios() for s in SOLVERS]
    assert sorted(keys) == sorted(expected)
    for r in rows:
        if r["solver"] == "no-such-solver":
            assert "not available" in r["failed"]
        else:
            assert r["failed"] == "", r["failed"]
            assert int(r["steps"]) > 0


def _close(shown: str, value: float, integer: bool) -> bool:
    if integer:
        return shown == str(int(value))
    return math.isclose(float(shown), value, rel_tol=5e-3, abs_tol=1e-300)


def test_html_and_markdown_tables_match_csv(built: report.ReportResult) -> None:
    out = built.out
    rows = {(r["scenario"], r["level"], r["solver"]): r for r in _csv(out)}
    scale = {c.key: c for c in COLUMNS}
    page = _parse(out)
    seen = 0
    assert {(t["scenario"], t["level"]) for t in page.tables} == {
        (sc, "velocity") for sc in _scenarios()
    }
    for t in page.tables:
        for cells in t["rows"]:
            if not cells:
                continue
            solver = cells["solver"][0]
            ref = rows[(t["scenario"], t["level"], solver)]
            for key, (raw, shown) in cells.items():
                if key == "solver":
                    continue
                assert raw == ref[key], (solver, key)
                if ref[key] == "":
                    assert shown.startswith("-")
                    continue
                col = scale.get(key)
                if col is None:  # an extra column: value as shown, then the margin
                    assert _close(shown.split()[0], float(ref[key]), False), (key, shown)
                    continue
                assert _close(shown, float(ref[key]) * col.scale, col.integer), (key, shown)
                seen += 1
    assert seen >= len(COLUMNS) * 3 * len(_scenarios())
    # the Markdown tables: the same numbers under each scenario's heading
    md = (out / "report.md").read_text()
    for sc in _scenarios():
        part = md.split(f"### {sc}, velocity level", 1)[1].split("\n\n", 2)[1]
        lines = [ln for ln in part.splitlines() if ln.startswith("|")]
        head = [h.strip() for h in lines[0].strip("|").split("|")]
        for ln in lines[2:]:
            cells = [c.strip().strip("*") for c in ln.strip().strip("|").split("|")]
            ref = rows[(sc, "velocity", cells[head.index("solver")])]
            for col in COLUMNS:
                j = next(i for i, h in enumerate(head) if h.startswith(col.header))
                if ref[col.key] == "":
                    assert cells[j] == "-"
                else:
                    assert _close(cells[j], float(ref[col.key]) * col.scale, col.integer)


def test_no_ranking_and_the_claims_table(built: report.ReportResult) -> None:
    """The mean rank is gone (it put a chattering law above smooth ones): the page has
    the claims table, a row per claim of the scenarios it ran, a verdict per solver,
    and each scenario's numbers without a rank column or a "best" in bold."""
    from contopt.report.claims import CLAIMS, applies

    md = (built.out / "report.md").read_text()
    assert "## Claims of the paper" in md and "mean position" not in md
    part = md.split("## Claims of the paper", 1)[1].split("\n## ", 1)[0]
    claims_part = part[part.index("| claim (figure)") :]
    lines = [ln for ln in claims_part.split("\n\n", 1)[0].splitlines() if ln.startswith("|")]
    head = [h.strip() for h in lines[0].strip("|").split("|")]
    assert head[:5] == [
        "claim (figure)",
        "scenario",
        "metric and threshold",
        "mechanism required",
        "paper",
    ]
    assert head[5:] == list(dict.fromkeys(r.spec.solver for r in built.records))
    ran = {(r.spec.scenario, r.spec.level) for r in built.records}
    expected = [(c, sc) for c in CLAIMS for sc, lv in ran if lv == c.level and applies(c, sc)]
    assert len(lines) - 2 == len(expected) > 0
    for ln in lines[2:]:
        cells = [c.strip().strip("*") for c in ln.strip().strip("|").split("|")]
        for c in cells[5:]:
            assert c == "-" or re.search(r"\b(holds|fails|not tested)\b", c), cells
            assert not re.search(r":\s*(yes|no)\b", c), cells  # words, not yes/no
    scen = md.split("### exp1, velocity level", 1)[1].split("\n\n", 2)[1]
    rows = [ln for ln in scen.splitlines() if ln.startswith("|")]
    assert "rank" not in rows[0] and not any("**" in ln for ln in rows[2:])
    assert "step time" not in rows[0]  # timing is apart, in the Compute time section
    assert "## Compute time (measured on this machine)" in md
    assert "**Preview.**" in part  # time-scaled runs: their verdicts are a preview


def _push_run(tmp_path: Path, name: str, scenario: str, solver: str, band: bool) -> Any:
    """A force run on a synthetic PA-10 trace: E1 pushed from 1 s to 3 s, stopping at
    2.2 s; with ``band`` a limit row in its band from 2.1 s."""
    import json

    import numpy as np

    from contopt.report.runs import RunRecord, RunSpec

    t = np.arange(0.0, 4.0, 0.01)
    joints = ["S1", "S2", "S3", "E1", "E2", "W1", "W2"]
    rows = [f"{j}_{s}" for j in joints for s in ("min", "max")]
    dq = np.zeros((t.size, 7))
    dq[(t >= 1.0) & (t < 2.2), 3] = 0.5
    a = np.zeros((t.size, len(rows)))
    if band:
        a[t >= 2.1, rows.index("W2_max")] = 0.4
    folder = tmp_path / name
    folder.mkdir()
    np.savez(folder / "trace.npz", t=t, q=np.cumsum(dq, axis=0) * 0.01, dq=dq, activations=a)
    meta = {
        "joint_names": joints,
        "row_names": rows,
        "events": {"force": [{"start": 1.0, "stop": 3.0}], "move_target": []},
    }
    (folder / "trace_meta.json").write_text(json.dumps(meta))
    spec = RunSpec(scenario, "force", solver, "torque", 4.0, 1.0, "")
    return RunRecord(spec, {"time_scale": 1.0, "diverged": False, "failed": None}, folder)


def test_a_lock_that_also_appears_without_the_limits_is_no_lock(tmp_path: Path) -> None:
    """force "Joint 4 locked": E1 stops with a row in its band; it holds only when the
    same law without the joint-limit level (the counterfactual run) does not stop E1;
    without that run the row is not tested and says so."""
    from contopt.report.claims import CLAIMS, counterfactual_of, evaluate, verdict_text

    claim = {c.key: c for c in CLAIMS}["force-locked"]
    assert claim.counterfactual == "limits_priority=none"
    assert (
        counterfactual_of(
            "force:damping=0.0", "limits_priority=none", ["force", "force:limits_priority=none"]
        )
        is None
    )
    assert (
        counterfactual_of(
            "force:damping=0.0",
            "limits_priority=none",
            ["force", "force:limits_priority=none,damping=0.0"],
        )
        == "force:limits_priority=none,damping=0.0"
    )
    lawful = _push_run(tmp_path, "a", "force", "continuous", band=True)
    groups = {("force", "torque"): [lawful]}
    (row,) = [r for r in evaluate(groups, ["continuous"]) if r.claim.key == "force-locked"]
    v = row.verdicts["continuous"]
    assert v.holds is None and "no counterfactual run" in v.note
    # without the limits E1 stops as well: a coincidence of the set-up, no lock
    free = _push_run(tmp_path, "b", "force:limits_priority=none", "continuous", band=False)
    groups[("force:limits_priority=none", "torque")] = [free]
    (row,) = [r for r in evaluate(groups, ["continuous"]) if r.claim.key == "force-locked"]
    v = row.verdicts["continuous"]
    assert v.value == 0.0 and v.counterfactual == 0.0 and v.holds is False
    assert "limits_priority=none: 0, passes too" in verdict_text(v, claim, "continuous")
    # without the limits E1 keeps moving: the lock is the limit's
    moving = _push_run(tmp_path, "c", "force:limits_priority=none", "continuous", band=False)
    arrays = dict(np.load(moving.folder / "trace.npz"))
    arrays["dq"][(arrays["t"] >= 1.0) & (arrays["t"] < 3.0), 3] = 0.5
    np.savez(moving.folder / "trace.npz", **arrays)
    groups[("force:limits_priority=none", "torque")] = [moving]
    (row,) = [r for r in evaluate(groups, ["continuous"]) if r.claim.key == "force-locked"]
    v = row.verdicts["continuous"]
    assert v.holds is True and v.counterfactual == 1.0


def test_exp2_at_the_limit_then_away_from_it() -> None:
    """exp2's Fig. 7 rows on a synthetic trace: a row held (h 0.8) while the target is
    infeasible (1 s to 4 s), out of its band at the end; "as close as possible" is a
    ratio to the hierarchical QPs' smallest error."""
    from contopt.report.claims import CLAIMS, Verdict, relative_to_optimum
    from contopt.report.runs import RunRecord, RunSpec

    claims = {c.key: c for c in CLAIMS}
    t = np.arange(0.0, 6.0, 0.01)
    a = np.zeros((t.size, 4))
    a[(t >= 1.5) & (t < 4.2), 2] = 0.8
    meta = {"events": {"move_target": [{"at": 1.0}, {"at": 4.0}], "force": []}}
    tr = ({"t": t, "activations": a, "task_error": np.ones((t.size, 2))}, meta)
    held, away = claims["exp2-at-limit"], claims["exp2-leaves-limits"]
    assert held.measure({}, tr) == 0.8 and away.measure({}, tr) == 0.0
    a[t >= 5.4, 2] = 0.6  # still held at the end: it has not moved away
    assert math.isclose(away.measure({}, tr), 0.75) and away.limit(1.0) == 0.5
    a[(t >= 3.5) & (t < 4.0), 2] = 0.2  # slips out of the hold before the return
    assert held.measure({}, tr) == 0.2
    closest = claims["exp2-closest"]
    spec = RunSpec("exp2", "exp2", "x", "velocity", 6.0, 1.0, "")
    ok = RunRecord(spec, {"diverged": False, "failed": None}, None)
    vs = {"continuous": Verdict(0.284, True), "hqp-daqp": Verdict(0.182, True)}
    out = relative_to_optimum(closest, vs, {"continuous": ok, "hqp-daqp": ok})
    assert math.isclose(out["continuous"].value, 0.284 / 0.182) and not out["continuous"].holds
    assert out["hqp-daqp"].value == 1.0 and out["hqp-daqp"].holds
    alone = relative_to_optimum(closest, {"continuous": vs["continuous"]}, {"continuous": ok})
    assert alone["continuous"].holds is None


def test_verdicts_in_words_a_summary_per_law_and_html_cells() -> None:
    """A verdict reads "holds"/"fails" and "as the paper"/"unlike the paper" (no
    "2: no" double negative); the per-law summary counts them; HTML table cells render
    code spans, prose is left-aligned and numbers right-aligned."""
    from contopt.report.claims import CLAIMS, ClaimRow, Verdict, law_summary, verdict_text
    from contopt.report.write import Cell, Table, to_html

    jumps = {c.key: c for c in CLAIMS}["exp1-jumps"]  # the paper: pinv holds, continuous not
    smooth, jerky = Verdict(0.01, False), Verdict(0.9, True)
    assert verdict_text(smooth, jumps, "continuous") == "0.01: fails, as the paper"
    assert verdict_text(jerky, jumps, "continuous") == "0.9: holds, unlike the paper"
    assert verdict_text(jerky, jumps, "hqp-daqp") == "0.9: holds"
    assert verdict_text(Verdict(None, None, "failed"), jumps, "pinv") == "not tested (failed)"
    rows = [ClaimRow(jumps, "exp1", 1.0, {"continuous": jerky, "pinv": jerky})]
    table = law_summary(rows, ["continuous", "pinv"])
    by = {r[0].text: [c.text for c in r[1:]] for r in table.rows}
    assert by["`continuous`"] == ["1", "0", "0", "0 of 1", "exp1-jumps"]
    assert by["`pinv`"] == ["1", "0", "0", "1 of 1", "-"]
    page = to_html([Table(["a", "b"], [[Cell("`exp1` scenario"), Cell("1.5e-03")]])], "t")
    assert "<code>exp1</code> scenario" in page and "`" not in page.split("<body>")[1]
    assert '<td class="num">1.5e-03</td>' in page and "<td><code>" in page


def test_only_a_full_length_report_has_no_preview_note() -> None:
    from types import SimpleNamespace

    from contopt.report.page import _preview_note

    def plan(*scales: float) -> Any:
        return SimpleNamespace(scenarios=[SimpleNamespace(duration_scale=s) for s in scales])

    assert _preview_note(plan(1.0, 1.0)) == []
    (note,) = _preview_note(plan(1.0, 0.3, 0.5))
    assert "0.3, 0.5" in note.text and "preview" in note.text


def test_the_departures_from_the_paper_follow_the_claims(built: report.ReportResult) -> None:
    """The section generated from the scenario files' [paper] tables sits after the
    claims table, in the Markdown and the HTML, with every departure, explanation and
    search of the report's scenarios (tests/test_departures.py checks the section
    itself on every built-in scenario)."""
    from contopt.report.departures import ANCHOR
    from contopt.report.write import _html_inline
    from contopt.sim.scenario import load_scenario

    md = (built.out / "report.md").read_text()
    page = (built.out / "index.html").read_text()
    heading = "## Departures from the paper"
    assert heading in md and f'<h2 id="{ANCHOR}">' in page
    assert md.index("## Claims of the paper") < md.index(heading)
    assert md.index(heading) < md.index("## The paper's figures")
    part = md.split(heading, 1)[1].split("\n## ", 1)[0]
    files = {r.spec.scenario.partition(":")[0] for r in built.records}
    notes = [load_scenario(n).paper for n in files]
    assert any(p.departures for p in notes), files
    for p in notes:
        for text in [d.text for d in p.departures] + list(p.explanations.values()):
            assert text in part and _html_inline(text) in page
        for s in p.searches:
            assert f"**{s.describe()}**: {s.what}" in part


def test_second_report_reuses_runs_and_goes_on_without_gl(
    built: report.ReportResult, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The same configuration again: every run comes from runs/. No OpenGL platform
    works (a backend name MuJoCo refuses): the page says so, without pictures."""
    import contopt.report.render as render

    out = tmp_path / "again"
    shutil.copytree(built.out, out)
    monkeypatch.setattr(render, "BACKENDS", ("no-such-gl",))
    monkeypatch.delenv("MUJOCO_GL", raising=False)
    res = report.build_report(
        out,
        scenarios=_scenarios(),
        solvers=SOLVERS,
        levels=["velocity"],
        jobs=1,
        verify=False,
        duration_scale=SCALE,
        progress=False,
    )
    ran = [r for r in res.records if r.spec.solver != "no-such-solver"]
    assert ran and all(r.cached for r in ran)
    before = {(r.spec.label): r.metrics for r in built.records}
    for r in ran:
        assert r.metrics["max_command_jump"] == before[r.spec.label]["max_command_jump"]
    assert res.gl is not None and res.gl.backend is None
    page = (out / "index.html").read_text()
    assert "No pictures of the arm: no OpenGL platform worked" in page
    assert "-arm.png" not in page
    assert not list((out / "figures").glob("*-arm.png"))


def test_interrupted_report_does_not_look_complete(
    built: report.ReportResult, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    out = tmp_path / "killed"
    shutil.copytree(built.out, out)
    assert (out / "index.html").is_file()

    def killed(*args: Any, **kwargs: Any) -> Any:
        raise KeyboardInterrupt

    monkeypatch.setattr(report, "execute", killed)
    with pytest.raises(KeyboardInterrupt):
        report.build_report(
            out,
            scenarios=["exp1"],
            solvers=["continuous"],
            verify=False,
            duration_scale=SCALE,
            progress=False,
            render=False,
        )
    assert not (out / "index.html").exists()
    assert not (out / "report.md").exists()


def _chromium(*args: str, tmp: Path) -> subprocess.CompletedProcess[str]:
    cmd = [
        str(CHROMIUM),
        "--headless",
        "--no-sandbox",
        "--disable-gpu",
        "--disable-quic",
        "--no-first-run",
        "--disable-background-networking",
        "--disable-component-update",
        "--disable-sync",
        f"--user-data-dir={tmp / 'chrome-profile'}",
        *args,
    ]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=60)


_CHECK = """<script>
window.addEventListener("load", function () {
  var imgs = Array.prototype.slice.call(document.images);
  var bad = imgs.filter(function (i) { return !i.complete || i.naturalWidth === 0; })
                .map(function (i) { return i.getAttribute("src"); });
  var p = document.createElement("pre");
  p.id = "image-check";
  p.textContent = JSON.stringify({n: imgs.length, broken: bad});
  document.body.appendChild(p);
});
</script>
<img src="figures/this-file-does-not-exist.png" alt="negative control">
</body>"""


@pytest.mark.skipif(
    not CHROMIUM.exists(),
    reason="no browser: /usr/bin/chromium is missing "
    "(apt-get install chromium; .ci/run installs it)",
)
def test_page_in_headless_browser(built: report.ReportResult, tmp_path: Path) -> None:
    out = built.out
    shot = tmp_path / "page.png"
    r = _chromium(
        "--screenshot=" + str(shot),
        "--window-size=1200,2000",
        (out / "index.html").resolve().as_uri(),
        tmp=tmp_path,
    )
    assert shot.is_file(), r.stderr[-2000:]
    import matplotlib.image as mpimg

    img = mpimg.imread(shot)
    assert img.shape[0] >= 1000 and img.shape[1] >= 1000
    rgb = img[..., :3]
    assert float(rgb.std()) > 0.02, "the screenshot is blank"
    assert len(np.unique((rgb * 255).astype(np.uint8).reshape(-1, 3), axis=0)) > 50
    # every <img> loads: a copy of the page beside it, with a script that lists the images
    # whose naturalWidth is 0 (and one deliberately missing image as a negative control)
    check = out / "_image_check.html"
    check.write_text((out / "index.html").read_text().replace("</body>", _CHECK))
    try:
        r = _chromium(
            "--dump-dom", "--virtual-time-budget=10000", check.resolve().as_uri(), tmp=tmp_path
        )
    finally:
        check.unlink()
    m = re.search(r'<pre id="image-check">(.*?)</pre>', r.stdout, re.S)
    assert m, f"the check script did not run: {r.stderr[-2000:]}"
    res = json.loads(m.group(1).replace("&quot;", '"').replace("&amp;", "&"))
    assert res["n"] == len(_parse(out).images) + 1
    assert res["broken"] == ["figures/this-file-does-not-exist.png"]


def test_worker_crash_is_a_row_not_a_crash(tmp_path: Path) -> None:
    """A task that kills its worker process costs that task alone: it is recorded as
    such, and the run beside it (in a worker of its own) is not affected."""
    import os

    from contopt.report.runs import Extra, execute

    plan = report.make_plan(["exp1"], ["continuous"], ["velocity"], False, 0.02)
    recs, extra = execute(
        plan.specs, tmp_path / "runs", jobs=2, extras=[Extra("crash", os._exit, (3,), 1e9)]
    )
    assert "died" in extra["crash"]["error"]
    assert not recs[0].metrics.get("failed") and recs[0].metrics["steps"] > 0


class _OnFirstStep:
    """A progress bar that calls ``action`` when the first item is done."""

    def __init__(self, action: Any) -> None:
        self.action = action
        self.labels: list[str] = []

    def step(self, label: str, n: int = 1) -> None:
        self.labels.append(label)
        if len(self.labels) == 1:
            self.action()


def test_a_run_whose_worker_dies_is_a_failed_row(tmp_path: Path) -> None:
    """Its worker killed mid-run (as by a crash in native code), the long run is
    ``failed``; the short one beside it, in the other worker, is a result."""
    import multiprocessing as mp

    from contopt.report.runs import DIED, execute

    long = report.make_plan(["exp1"], ["continuous"], ["velocity"], False, 1.0).specs
    short = report.make_plan(["exp1"], ["continuous"], ["velocity"], False, 0.02).specs

    def kill_the_workers() -> None:  # the short run's worker is idle by now
        for proc in mp.active_children():
            proc.kill()

    bar = _OnFirstStep(kill_the_workers)
    recs, _ = execute(long + short, tmp_path / "runs", jobs=2, progress=bar)  # type: ignore[arg-type]
    assert recs[0].metrics["failed"] == DIED and recs[0].folder is None
    assert not recs[1].metrics.get("failed") and recs[1].metrics["steps"] > 0
    assert len(bar.labels) == 2
    assert not mp.active_children()


def test_a_run_beyond_its_time_allowance_is_a_failed_row(tmp_path: Path) -> None:
    """``--timeout`` is a safety net: a run beyond it is an error, not a result."""
    import contopt.report.runs as rr

    plan = report.make_plan(["exp1"], ["continuous"], ["velocity"], False, 1.0, timeout=1.0)
    recs, _ = rr.execute(plan.specs, tmp_path / "runs")
    assert recs[0].metrics["failed"] == "timed out after 1 s of wall time"
    assert recs[0].metrics["run_error"] == recs[0].metrics["failed"]
    assert recs[0].folder is None


def test_no_wall_time_limit_by_default() -> None:
    """The runs a report completes do not depend on the machine's speed: no budget and
    no time-out unless asked for (the key of a run does not hold one either)."""
    import math

    import contopt.report.runs as rr

    plan = report.make_plan(None, ["continuous"], None, False)
    assert plan.specs and all(math.isinf(s.timeout) for s in plan.specs)
    assert all(rr.time_allowance(s) is None for s in plan.specs)
    timed = report.make_plan(["exp1"], ["continuous"], ["velocity"], False, timeout=5.0)
    assert (
        timed.specs[0].key()
        == report.make_plan(["exp1"], ["continuous"], ["velocity"], False).specs[0].key()
    )


def test_a_report_with_a_run_error_says_so_and_exits_1(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """A solver that is not available is a run error: the page says so at its top, the
    command exits 1 with one line; a law that diverges or fails during its run is a
    result (exit 0, tested by the other report tests)."""
    out = tmp_path / "rep"
    rc = cli_main(
        [
            "report",
            "--no-verify",
            "--scenarios",
            "exp1",
            "--solvers",
            "pinv",
            "hqp-nosuch",
            "--level",
            "velocity",
            "--duration-scale",
            "0.02",
            "--out",
            str(out),
        ]
    )
    assert rc == 1
    last = capsys.readouterr().err.strip().splitlines()[-1]  # after the progress lines
    assert last.startswith("contopt report: error: 1 of 2 runs could not be made")
    assert "hqp-nosuch" in last
    html = (out / "index.html").read_text()
    assert "1 of 2 runs could not be made" in html
    assert html.index("could not be made") < html.index("Claims of the paper")


def test_an_interrupted_execute_leaves_no_worker(tmp_path: Path) -> None:
    """Ctrl-C (here: from the progress bar, in the calling thread) while a run and the
    verification suite's stand-in are running: every worker of both pools is killed."""
    import multiprocessing as mp
    import time

    from contopt.report.runs import Extra, execute

    def interrupt() -> None:
        raise KeyboardInterrupt

    plan = report.make_plan(["exp1"], ["continuous"], ["velocity"], False, 0.02)
    t0 = time.monotonic()
    with pytest.raises(KeyboardInterrupt):
        execute(
            plan.specs,
            tmp_path / "runs",
            extras=[Extra("slow", time.sleep, (120,), 1e9)],
            progress=_OnFirstStep(interrupt),  # type: ignore[arg-type]
        )
    assert time.monotonic() - t0 < 60
    assert not mp.active_children()


def test_a_quick_verification_is_not_reused_by_a_full_report(tmp_path: Path) -> None:
    from contopt.report.verify import fresh_verification, verification_fingerprint

    dest = tmp_path / "rep" / "verify"
    dest.mkdir(parents=True)
    (dest / "report.json").write_text(json.dumps({"meta": {"profile": "quick"}, "results": []}))
    (dest / "fingerprint.txt").write_text(verification_fingerprint() + "\n")
    assert fresh_verification(dest, "quick") == str(dest)
    assert fresh_verification(dest, "ci") is None  # a preview does not stand for the suite
    (dest / "report.json").write_text(json.dumps({"meta": {"profile": "ci"}, "results": []}))
    assert fresh_verification(dest, "ci") == str(dest)
    assert fresh_verification(dest, "quick") == str(dest)  # a stronger one will do


def test_a_hopeless_run_is_stopped_before_its_budget() -> None:
    import time

    from contopt.sim.budget import Budget, BudgetExceeded

    def solve_velocity() -> str:
        time.sleep(0.01)
        return "ok"

    # 10 ms a step, 10,000 steps: about 100 s projected against a budget of 10 s
    clock = Budget(10.0, project_after=0.05).start(steps=10_000)
    t0 = time.perf_counter()
    with pytest.raises(BudgetExceeded, match="at its pace"):
        for k in range(1000):
            clock.check(k)
            solve_velocity()
    assert time.perf_counter() - t0 < 1.0
    # the same pace within the budget runs on
    clock = Budget(10.0, project_after=0.05).start(steps=20)
    answers = []
    for k in range(20):
        clock.check(k)
        answers.append(solve_velocity())
    assert all(a == "ok" for a in answers)


def test_the_budget_is_a_parameter_of_simulate() -> None:
    """What the report passes each run: a spent budget, or a hopeless pace, ends the run
    as ``failed`` with the part simulated."""
    from contopt.sim.budget import Budget
    from contopt.sim.runner import simulate

    m = simulate("exp1", "continuous", duration=0.05, budget=Budget(0.0)).metrics
    assert m["failed"] == (
        "BudgetExceeded at t = 0.000 s: stopped after the run's budget of 0 s of wall time "
        "(the metrics cover the part simulated)"
    )
    assert m["steps"] == 0
    hopeless = Budget(10.0, project_after=0.0, project_margin=1e-9)
    m = simulate("exp1", "continuous", duration=0.05, budget=hopeless).metrics
    assert m["failed"].startswith("BudgetExceeded at t = 0.001 s: stopped: at its pace the run")
    assert m["failed"].endswith("beyond its budget of 10 s (the metrics cover the part simulated)")
    assert m["steps"] == 1
    assert not simulate("exp1", "continuous", duration=0.05, budget=Budget(60.0)).metrics["failed"]


def test_the_run_cache_key_reads_the_simulation_code_only(tmp_path: Path) -> None:
    """The fingerprint in every run's key covers the code a run executes (solvers,
    robot, simulation, core), not the report, bench, supervision, verification or command
    line: editing those must not throw away the cached runs. Checked in this checkout and
    in an installed layout (``contopt/solvers`` inside ``contopt``)."""
    from contopt.report.runs import fingerprint_files

    def check(names: set[str]) -> None:
        for needed in (
            "contopt/sim/loop.py",
            "contopt/inverse.py",
            "contopt/solvers/continuous.py",
            "contopt/solvers/backends/daqp_.py",
            "contopt/robot/models/pa10.xml",
        ):
            assert needed in names, needed
        for part in ("report/", "bench/", "runtime/", "cli.py", "verification/"):
            assert not any(n.startswith(f"contopt/{part}") for n in names), part

    here = dict(fingerprint_files())
    check(set(here))
    # the same sources laid out as pip installs them
    installed = tmp_path / "contopt"
    for name, path in here.items():
        dest = tmp_path / name
        dest.parent.mkdir(parents=True, exist_ok=True)
        dest.write_bytes(path.read_bytes())
    for extra in ("report/build.py", "verification/suite.py", "solvers/__init__.py"):
        (installed / extra).parent.mkdir(parents=True, exist_ok=True)
        (installed / extra).touch()
    layout = {"contopt": installed, "contopt/solvers": installed / "solvers"}
    names = [n for n, _ in fingerprint_files(layout)]
    assert len(names) == len(set(names))  # nothing counted twice
    check(set(names))
    assert set(names) == set(here)


def test_a_report_inside_the_checkout_does_not_count_its_own_files_as_modified(
    tmp_path: Path,
) -> None:
    """Provenance: the committed example is rebuilt in place; its own rewritten files must
    not make the tree look modified (config.json's ``git.modified_files``)."""
    import shutil
    import subprocess

    from contopt.runtime.provenance import git_state

    if shutil.which("git") is None:
        pytest.skip("git is not installed")

    def git(*args: str) -> None:
        subprocess.run(["git", "-C", str(tmp_path), *args], check=True, capture_output=True)

    git("init", "-q")
    (tmp_path / "code.py").write_text("x = 1\n")
    (tmp_path / "reports" / "example").mkdir(parents=True)
    (tmp_path / "reports" / "example" / "metrics.csv").write_text("a\n")
    git("add", ".")
    git("-c", "user.name=t", "-c", "user.email=t@t", "commit", "-qm", "x")
    out = tmp_path / "reports" / "example"
    assert git_state(root=tmp_path)["modified_files"] == 0  # type: ignore[index]
    (out / "metrics.csv").write_text("b\n")
    assert git_state(root=tmp_path)["modified_files"] == 1  # type: ignore[index]
    assert git_state(exclude=out, root=tmp_path)["modified_files"] == 0  # type: ignore[index]
    (tmp_path / "code.py").write_text("x = 2\n")
    assert git_state(exclude=out, root=tmp_path)["modified_files"] == 1  # type: ignore[index]


def test_every_law_of_a_scenario_runs_with_the_same_settings(tmp_path: Path) -> None:
    """Fair comparison: one damping and one rank tolerance per scenario, given to every
    law (no per-solver table), and a damped scenario is also run undamped."""
    import contopt
    from contopt import ScenarioError
    from contopt.sim import load_scenario
    from contopt.sim.control import solver_options

    for name in list_scenarios():
        sc = load_scenario(name)
        for solver in contopt_solvers():
            built: Any = contopt.make_solver(solver, **solver_options(solver, sc))
            lam = sc.damping
            if solver in ("continuous", "pinv"):
                assert built.options.damping == lam and built.options.rcond == sc.rcond
            elif solver.startswith("hqp-"):
                assert built.damping == lam and built.rcond == sc.rcond
            elif solver.startswith("wqp-") and lam > 0:
                assert built.damping == lam**2
    bad = tmp_path / "per_solver.toml"
    bad.write_text(
        "duration = 1.0\nq0 = [0, 0, 0, 0, 0, 0, 0]\n[solver]\ndamping = 0.02\n"
        '[solver.pinv]\ndamping = 0.0\n[[stack]]\nkind = "posture"\n'
    )
    with pytest.raises(ScenarioError, match=r"solver\.pinv: unknown field"):
        load_scenario(bad)
    plan = report.make_plan(None, ["continuous"], None, False)
    names = {sp.name for sp in plan.scenarios}
    for sp in plan.scenarios:
        if sp.scenario.damping > 0:
            assert f"{sp.name},damping=0.0" in names or f"{sp.name}:damping=0.0" in names


def contopt_solvers() -> list[str]:
    import contopt

    return [s for s in report.DEFAULT_SOLVERS if s in contopt.available_solvers()]


def test_claim_verdicts_and_their_thresholds() -> None:
    """A claim holds when its measure passes its threshold (divided by the time scale for
    command jumps); a run error tests nothing; variants without damping are the same
    experiment."""
    from contopt.report.claims import CLAIMS, base_name, verdict
    from contopt.report.runs import RunRecord, RunSpec

    claims = {c.key: c for c in CLAIMS}
    spec = RunSpec("exp1", "exp1", "pinv", "velocity", 5.0, 0.5, "")

    def rec(**m: Any) -> RunRecord:
        return RunRecord(spec, {"time_scale": 0.5, "diverged": False, "failed": None, **m}, None)

    assert verdict(claims["exp1-chatter"], rec(activation_switches=218)).holds is True
    assert verdict(claims["exp1-chatter"], rec(activation_switches=2)).holds is False
    jumps = claims["exp1-jumps"]
    assert jumps.limit(0.5) == 2 * jumps.limit(1.0)
    key = "max_command_discontinuity_outside_events"
    assert verdict(jumps, rec(**{key: 0.4})).holds is False  # < 0.5
    smooth = verdict(jumps, rec(**{key: 0.01, "max_command_jump_outside_events": 1.06}))
    assert smooth.holds is False and smooth.aside == 1.06  # a steep ramp: not a jump
    assert verdict(jumps, rec(**{key: 0.6})).holds is True
    err = rec(run_error="not available", activation_switches=None)
    assert verdict(claims["exp1-chatter"], err).holds is None
    assert base_name("exp2:limits_priority=bottom,damping=0.0") == "exp2:limits_priority=bottom"
    assert base_name("exp2:damping=0.0") == "exp2" and base_name("exp1") == "exp1"
    assert {c.figure.split(",")[0].split("-")[0] for c in CLAIMS} >= {
        "Fig. 2",
        "Figs. 2",
        "Fig. 3",
        "Fig. 4",
        "Fig. 5",
        "Fig. 6",
        "Fig. 7",
    }


def test_a_claim_with_a_mechanism_shows_the_value_and_the_mechanism_apart() -> None:
    """puma "resists": a run where J3 stops (the value passes) without J3 and J4 in
    their bands (no mechanism) shows its value, fails the claim, and says which part
    missed; with both in band it holds; other overrides than the limits' place keep the
    claim rows (a servo gain, damping), the limits' place does not."""
    import numpy as np

    from contopt.report.claims import CLAIMS, ClaimRow, applies, claims_table, judge

    claim = {c.key: c for c in CLAIMS}["puma-resists"]
    assert claim.requires is not None
    t = np.arange(0.0, 4.0, 0.01)
    dq = np.zeros((t.size, 6))
    dq[(t >= 1.0) & (t < 2.2), 2] = 0.5  # J3 pushed, then stops
    rows = [f"J{i}_{s}" for i in range(1, 7) for s in ("min", "max")]
    a = np.zeros((t.size, len(rows)))
    a[t >= 2.1, rows.index("J3_max")] = 0.4
    meta = {
        "joint_names": [f"J{i}" for i in range(1, 7)],
        "row_names": rows,
        "events": {"force": [{"start": 1.0, "stop": 3.0}], "move_target": []},
    }
    arrays = {"t": t, "q": np.cumsum(dq, axis=0) * 0.01, "dq": dq, "activations": a}
    m = {"time_scale": 1.0, "diverged": False, "failed": None}
    v = judge(claim, m, (arrays, meta), 1.0)
    assert v.value == 0.0 and v.meets is True and v.condition is False and v.holds is False
    a[t >= 2.0, rows.index("J4_min")] = 0.3
    v2 = judge(claim, m, (arrays, meta), 1.0)
    assert v2.holds is True and v2.condition is True
    table = claims_table([ClaimRow(claim, "puma_force", 1.0, {"pinv": v})], ["pinv"])
    assert "mechanism required" in table.headers
    assert "value passes, mechanism no" in table.rows[0][-1].text
    assert "fails" in table.rows[0][-1].text
    exp1 = {c.key: c for c in CLAIMS}["exp1-task"]
    assert applies(exp1, "exp1:servo_gain=100") and applies(exp1, "exp1:damping=0.0")
    assert not applies(exp1, "exp1:limits_priority=none")
    bottom = {c.key: c for c in CLAIMS}["exp2-bottom-violated"]
    assert applies(bottom, "exp2:limits_priority='bottom',damping=0.0")
    assert not applies(bottom, "exp2")


def test_figures_are_vector_and_raster_and_no_text_overlaps(
    built: report.ReportResult, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Every figure of the page exists as PNG (150 dpi or more) and PDF; redrawn here in
    this process, no two texts of any figure overlap (their rendered boxes), and every
    text is at least 9 pt."""
    from contopt.report import figures as figs
    from contopt.report import paper

    html = (built.out / "index.html").read_text()
    srcs = re.findall(r'<img[^>]+src="(figures/[^"]+\.png)"', html)
    plots = [s for s in srcs if not s.endswith("-arm.png")]  # the arm: a rendered picture
    assert plots
    for s in plots:
        png = built.out / s
        assert png.is_file() and png.with_suffix(".pdf").is_file(), s
        with png.open("rb") as fh:  # PNG pHYs chunk: pixels per metre
            data = fh.read(4096)
        i = data.find(b"pHYs")
        assert i > 0, s
        ppm = int.from_bytes(data[i + 4 : i + 8], "big")
        assert ppm * 0.0254 >= figs.MIN_DPI - 1, (s, ppm)
    # redraw every figure in this process and look at its texts
    monkeypatch.setattr(figs, "CHECK_LAYOUT", True)
    figs.LAYOUT.clear()
    groups = report._groups(built.records)
    colours = figs.solver_colours(list(dict.fromkeys(r.spec.solver for r in built.records)))
    for (sc, lv), recs in groups.items():
        items = [(r.spec.solver, str(r.folder) if r.folder else None, "") for r in recs]
        figs.group_figures(f"{sc}, {lv}", f"{sc}-{lv}", items, colours, str(tmp_path), 150)
    paper.draw_paper_figures(groups, tmp_path, 150)
    assert figs.LAYOUT, "no figure was drawn"
    bad = {name: pairs for name, pairs in figs.LAYOUT.items() if pairs}
    assert not bad, bad
    import matplotlib

    assert matplotlib.rcParams["font.size"] >= 9 and matplotlib.rcParams["xtick.labelsize"] >= 9


def test_the_overlap_check_sees_overlapping_text() -> None:
    """The check of the figures can fail: two labels drawn on each other are found."""
    from contopt.report import figures as figs

    fig, ax = figs.plt.subplots(figsize=(3, 2))
    ax.text(0.5, 0.5, "first label", transform=ax.transAxes)
    ax.text(0.52, 0.5, "second label", transform=ax.transAxes)
    ax.set_xlabel("apart")
    fig.canvas.draw()
    pairs = figs.text_overlaps(fig)
    figs.plt.close(fig)
    assert ("first label", "second label") in pairs
    assert not any("apart" in p for p in pairs)


def test_a_figure_is_rebuilt_from_the_kept_traces(
    built: report.ReportResult, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """``contopt figure NAME --from DIR``: the report keeps every run's trace, decimated
    (``traces/``), and one figure is drawn again from them, without the run cache."""
    from contopt.report.traces import BUCKETS, figure_names

    copy = tmp_path / "rep"
    shutil.copytree(built.out, copy, ignore=shutil.ignore_patterns("runs"))
    names = figure_names(copy)
    assert "paper-fig2-3" in names and "exp1-velocity-joints" in names
    for name in ("paper-fig2-3", "exp1-velocity-joints", "exp1-velocity-task-error"):
        out = tmp_path / "again"
        assert cli_main(["figure", name, "--from", str(copy), "--out", str(out)]) == 0
        assert (out / f"{name}.png").is_file() and (out / f"{name}.pdf").is_file()
    with np.load(next((copy / "traces").glob("*/trace.npz"))) as z:
        assert z["t"].size <= 2 * BUCKETS and z["q"].dtype == np.float32
    capsys.readouterr()
    assert cli_main(["figure", "no-such-figure", "--from", str(copy)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "no-such-figure" in err[0] and "paper-fig2-3" in err[0]


def test_decimation_keeps_the_band_of_a_chattering_signal() -> None:
    from contopt.report.traces import decimate

    t = np.arange(10_000) * 1e-3
    y = np.where(np.arange(10_000) % 2, 1.0, -1.0)  # chatters at every step
    d = decimate({"t": t, "q": np.column_stack([y, t])}, buckets=100)
    assert d["t"].size == 200 and d["q"].shape == (200, 2)
    assert d["q"][:, 0].min() == -1.0 and d["q"][:, 0].max() == 1.0  # the band is kept
    assert np.isclose(d["q"][-1, 1], t[-1], atol=1e-6)


def test_the_committed_example_keeps_its_traces_within_their_stated_size() -> None:
    example = Path(__file__).resolve().parent.parent / "reports" / "example"
    traces = example / "traces"
    if not traces.is_dir():
        pytest.skip("no committed example")
    size = sum(f.stat().st_size for f in traces.rglob("*") if f.is_file())
    assert size < 7e6, size  # README: "under 7 MB"
    assert (example / "figures").is_dir() and any(traces.iterdir())


@pytest.mark.parametrize(
    "corrupt",
    [
        lambda d: (d / "metrics.json").write_text("[]"),
        lambda d: (d / "metrics.json").write_text("null"),
        lambda d: (d / "metrics.json").write_text("{}"),
        lambda d: (d / "metrics.json").write_text(
            (d / "metrics.json").read_text().replace('"steps": 50', '"steps": "many"')
        ),
        lambda d: (d / "trace.npz").write_bytes((d / "trace.npz").read_bytes()[:100]),
        lambda d: (d / "trace.npz").write_bytes(b""),
        lambda d: (d / "trace_meta.json").write_text('{"trunc'),
        lambda d: (d / "key.json").write_text("{"),
    ],
)
def test_a_corrupt_cached_run_is_made_again(tmp_path: Path, corrupt) -> None:
    """A stored run is reused only when its key, the schema of its metrics and the
    digests of its files all check; otherwise the report makes it again."""
    import hashlib

    from contopt.report.runs import RunSpec, cached_record, execute_run

    spec = RunSpec("exp1", "exp1", "pinv", "velocity", 0.05, 1.0, "")
    out = execute_run(spec, str(tmp_path))
    folder = Path(out["folder"])
    assert out["metrics"]["steps"] == 50
    assert cached_record(spec, tmp_path) is not None  # intact: reused
    key = json.loads((folder / "key.json").read_text())
    assert (
        key["files"]["trace.npz"] == hashlib.sha256((folder / "trace.npz").read_bytes()).hexdigest()
    )
    corrupt(folder)
    assert cached_record(spec, tmp_path) is None


def test_switches_at_the_infeasible_target_count_only_that_phase() -> None:
    from contopt.report.claims import CLAIMS

    claim = next(c for c in CLAIMS if c.key == "exp2-chatter")
    t = np.arange(100) * 0.01
    a = np.zeros((100, 2))
    a[10:12, 0] = 0.5  # before the first move: not counted (2 switches)
    a[40:60:2, 1] = 1.0  # between the moves: 10 pulses, 20 switches
    a[80:82, 0] = 0.3  # after the second move: not counted
    meta = {"events": {"move_target": [{"at": 0.3}, {"at": 0.7}], "force": []}}
    assert claim.measure({}, ({"t": t, "activations": a}, meta)) == 20.0
    assert claim.measure({}, None) is None


def test_a_departure_or_a_comment_edited_keeps_the_runs() -> None:
    """The run key reads the scenario's content, not its notes: editing a departure,
    an explanation or a comment keeps every cached run; a change of the set-up does not."""
    from contopt.report.runs import RunSpec

    base = 'duration = 2.0  # s\n[paper]\ndepartures = ["a"]\n'
    spec = RunSpec("s", "s", "continuous", "velocity", 2.0, 1.0, base)
    notes = RunSpec(
        "s",
        "s",
        "continuous",
        "velocity",
        2.0,
        1.0,
        '# new comment\nduration = 2.0\n[paper]\ndepartures = ["b", "c"]\n',
    )
    setup = RunSpec("s", "s", "continuous", "velocity", 2.0, 1.0, "duration = 3.0\n")
    assert spec.key() == notes.key() != setup.key()


def test_torque_jump_claims_in_newton_metres_scale_as_an_acceleration() -> None:
    """Law (31)'s claims on jumps: thresholds in N m, divided by the time scale squared
    (a torque is an acceleration: 1/s^2 under a time scaling), one per experiment."""
    from contopt.report.claims import CLAIMS, TORQUE_JUMP

    claims = {c.key: c for c in CLAIMS}
    for key in ("exp1-jumps-torque", "exp2-jerky-torque", "force-jumps"):
        c = claims[key]
        assert c.level == "torque" and "[N m]" in c.metric and c.threshold == TORQUE_JUMP
        assert math.isclose(c.limit(0.5), 4 * c.limit(1.0))
        assert "time scale^2" in c.condition(0.5)
    assert math.isclose(claims["exp1-jumps"].limit(0.5), 2 * claims["exp1-jumps"].limit(1.0))
    twins = {c.key for c in CLAIMS if c.key.endswith("-torque")}
    assert {"exp1-task-torque", "exp2-returns-torque", "exp2-closest-torque"} <= twins


def test_a_failing_claim_stays_failed_whatever_its_counterfactual(tmp_path: Path) -> None:
    """A counterfactual can only make a claim fail: a verdict that fails on its own run
    (here the mechanism is missing) is not turned into "not tested" by a missing or
    unusable counterfactual run."""
    from contopt.report.claims import CLAIMS, Verdict, with_counterfactual
    from contopt.report.runs import RunRecord, RunSpec

    claim = {c.key: c for c in CLAIMS}["force-locked"]
    fails = Verdict(0.05, False, "", False, True)
    assert with_counterfactual(claim, fails, None) is fails
    spec = RunSpec("force:limits_priority=none", "force", "continuous", "torque", 4.0, 1.0, "")
    broken = RunRecord(spec, {"failed": "SolverError", "diverged": False}, None)
    assert with_counterfactual(claim, fails, broken).holds is False
    held = Verdict(0.05, True, "", True, True)
    assert with_counterfactual(claim, held, None).holds is None
