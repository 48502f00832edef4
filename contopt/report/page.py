"""The content of a report page, as blocks for both writers (:mod:`contopt.report.write`)."""

from __future__ import annotations

import os
from pathlib import Path
from typing import TYPE_CHECKING, Any

import contopt
from contopt.report.claims import claims_table, evaluate, law_summary
from contopt.report.departures import ANCHOR as DEPARTURES
from contopt.report.departures import section as departures_section
from contopt.report.render import GLStatus
from contopt.report.runs import RunRecord
from contopt.report.solvers import solvers_table
from contopt.report.verify import verification_blocks
from contopt.report.write import (
    Block,
    Bullets,
    Heading,
    Image,
    Para,
    anchor,
    failure_note,
    status_of,
    summary_table,
    timing_table,
)

if TYPE_CHECKING:
    from contopt.report.build import Plan


def _failure_line(r: RunRecord) -> str:
    """One failed run's line: its status and why (:func:`.write.failure_note`)."""
    why = failure_note(r.metrics, r.folder)
    return f"`{r.spec.solver}`: {status_of(r.metrics)}" + (f"; {why}" if why else "")


def stem(scenario: str, level: str) -> str:
    """File-name stem of a scenario at a level: ``exp2_limits_priority_bottom-torque``."""
    return "".join(c if c.isalnum() or c in "-_" else "_" for c in f"{scenario}-{level}")


def _header_comment(text: str) -> str:
    lines = []
    for line in text.splitlines():
        if not line.startswith("#"):
            break
        lines.append(line.lstrip("# ").rstrip())
    return lines[0] if lines else ""


def _bench_link(outdir: Path) -> str | None:
    for base in (Path.cwd(), Path(contopt.__file__).resolve().parent.parent):
        bench = base / "reports" / "bench"
        if bench.is_dir():
            target = bench / "README.md" if (bench / "README.md").is_file() else bench
            return os.path.relpath(target, outdir.resolve())
    return None


def page(
    plan: Plan,
    groups: dict[tuple[str, str], list[RunRecord]],
    figures: dict[Any, dict[str, str]],
    pictures: dict[str, Any],
    gl: GLStatus | None,
    verify_info: dict[str, Any],
    outdir: Path,
    command: str,
    config: dict[str, Any],
) -> list[Block]:
    """The report's content, for both writers."""
    v = config["versions"]
    records = [r for recs in groups.values() for r in recs]
    n_bad = sum(bool(status_of(r.metrics)) for r in records)
    errors = [r for r in records if r.metrics.get("run_error")]
    rows = evaluate(groups, plan.solvers)
    b: list[Block] = [
        Heading(1, "contopt report: continuous control law against its baselines"),
    ]
    if errors:
        b += [
            Para(
                f"**{len(errors)} of {len(records)} runs could not be made** (an error or a "
                "time-out, not a result of their law; `contopt report` exited 1). Their rows "
                "say `error`; the comparisons below leave them out:"
            ),
            Bullets([f"`{r.spec.label}`: {r.metrics['run_error']}" for r in errors]),
        ]
    b += [
        Para(
            'Simulated experiments of Mansard & Khatib, "Continuous control law from '
            'unilateral constraints" (ICRA 2008), section VI, run in MuJoCo with every '
            "control law behind the same controller interface: the continuous law (31) "
            "(`continuous`), the pseudo-inverse hierarchy with binary activations "
            "(`pinv`), lexicographic hierarchical QPs (`hqp-<backend>`) and weighted QPs "
            "(`wqp-<backend>`)."
            + (
                " Each scenario runs time-scaled (its `[quick] duration_scale`: the same "
                "path in configuration space in a fraction of the time, gains divided by the "
                "scale), as given under each scenario."
                if any(sp.duration_scale != 1 for sp in plan.scenarios)
                else ""
            )
        ),
        Heading(2, "Claims of the paper", "claims"),
        Para(
            "Each row is a claim of section VI, the number that tests it on a run, its "
            "threshold, what the paper says for the continuous law and the pseudo-inverse, "
            "and for every solver the value and whether the claim holds for its run, "
            "with, for the laws the paper speaks of, whether that is as the paper or "
            "unlike it (highlighted: as the paper). A claim that names the paper's "
            "mechanism (joints in their bands) shows the value and the mechanism apart. "
            "A run that diverged or whose law failed tests only the claims about its "
            'smoothness (not tested otherwise). A claim that says "because of the '
            "limit\" also reads the same law's run without the joint-limit level (the "
            'counterfactual), and "as close as possible" is a ratio to the '
            "hierarchical QPs' smallest error (at the scenario's damping). Jumps are the "
            "command's discontinuity (a step's change minus its neighbours' trend, which "
            "a steep ramp does not fake); their thresholds are divided by the run's time "
            "scale, a torque's by its square (a time-scaled run's gains are divided by "
            "it). The full numbers are under each scenario."
        ),
        *_preview_note(plan),
        Para(
            "Per solver, over the rows above: how many hold, fail or are not tested, "
            "and for the laws the paper speaks of how many read as the paper says."
        ),
        law_summary(rows, plan.solvers),
        claims_table(rows, plan.solvers),
        Heading(2, "Provenance", "provenance"),
        Para(
            f"Command: `{command}`. {config['date']}, {len(records)} runs "
            f"({sum(r.cached for r in records)} reused from `runs/`, {n_bad} failed or "
            f"diverged), contopt {v['contopt']} (code `{v['code']}`), numpy {v['numpy']}, "
            f"mujoco {v['mujoco']}, pinocchio {v['pin']}, qpsolvers {v['qpsolvers']}. "
            f"Revision {_revision(config)}; {config['machine']['cpu model']} "
            f"({config['machine']['cpus']} cores), BLAS {config['machine']['BLAS']}. "
            "Data: [metrics.csv](metrics.csv) (every metric of every run), "
            "[config.json](config.json) (versions, seeds, scenario files, solver settings), "
            "`traces/` (every run's trace, decimated: `contopt figure NAME --from` this "
            "folder draws a figure again)."
        ),
        Bullets(
            [
                f"[{sp.name}](#{anchor('scenario ' + sp.name)}): "
                f"{sp.scenario.description or _header_comment(sp.scenario.text)}"
                for sp in plan.scenarios
            ]
            + [
                f"[Departures from the paper](#{DEPARTURES})",
                "[Compute time](#compute-time)",
                "[Verification](#verification)",
            ]
        ),
        Heading(2, "Solvers", "solvers"),
        Para(
            "Every law of a scenario runs with the same numerical settings: its damping "
            "lam (the damped inverse of `continuous` and `pinv`, the damped increment of "
            "each level of `hqp-*`, lam^2 |x|^2 in `wqp-*`), its rank tolerance and its "
            "gains. A scenario that needs damping is also run undamped (`:damping=0`), "
            "every law both ways."
        ),
        solvers_table(plan.solvers, plan.scenarios),
    ]
    b += departures_section([(sp.name, sp.scenario) for sp in plan.scenarios])
    b += _paper_section(figures.get("paper", {}))
    written = {str(Path(p).name) for p in pictures.get("written", [])}
    for sp in plan.scenarios:
        b.append(Heading(2, f"Scenario {sp.name}", anchor("scenario " + sp.name)))
        desc = sp.scenario.description or ""
        comment = _header_comment(sp.scenario.text)
        b.append(
            Para(
                " ".join(x for x in (comment, desc and f"{desc[0].upper()}{desc[1:]}.") if x)
                + f" Own level: {sp.scenario.level}; simulated {sp.duration:g} s"
                + (
                    f" (time scale {sp.duration_scale:g} of the scenario)"
                    if sp.duration_scale != 1
                    else ""
                )
                + f"; seed {sp.scenario.seed}."
                + _as_run(sp)
            )
        )
        pic = f"{stem(sp.name, sp.scenario.level)}-arm.png"
        if pic in written:
            b.append(Image(f"figures/{pic}", f"{sp.name}: the arm at key instants"))
            main = sp.scenario.main_task
            if main is not None and main.kind == "visual":
                cap = (
                    "The arm at key instants (top) and the end-effector camera's view "
                    "(bottom: the target's points in red, the desired centroid +)."
                )
            else:
                cap = "The arm at key instants (the position target in red)."
            if sp.scenario.forces:
                cap += " The push, while it is on: purple arrow."
            if any(t.kind == "obstacle" for lv_ in sp.scenario.levels for t in lv_):
                cap += " The obstacle: translucent sphere."
            b.append(Para(cap))
        elif gl is not None and gl.backend is None:
            b.append(Para(f"No pictures of the arm: {gl.describe()}."))
        elif pictures.get("errors"):
            err = next((e for k, e in pictures["errors"].items() if k.endswith(pic)), None)
            if err:
                b.append(Para(f"No pictures of the arm: {err}"))
        for lv in sp.levels:
            recs = groups.get((sp.name, lv), [])
            if not recs:
                continue
            unit = "rad/s" if lv == "velocity" else "N m"
            b.append(
                Heading(
                    3,
                    f"{sp.name}, {lv} level" + (" (its own)" if lv == sp.scenario.level else ""),
                    anchor(f"{sp.name} {lv}"),
                )
            )
            b.append(summary_table(recs, unit, sp.name, lv))
            fails = [r for r in recs if status_of(r.metrics)]
            if fails:
                b.append(Bullets([_failure_line(r) for r in fails]))
            f = figures.get((sp.name, lv), {})
            captions = {
                "joints": "Joint positions normalised to their range (0 and 1: the limits, "
                "black; shaded: the buffer bands of eq. (33)), as in Figs. 2-7.",
                "command": f"The command [{unit}] sent to the robot.",
                "task_error": "Error of each level of the stack (log scale; an inequality "
                "level's error is its bound violation).",
                "activations": "Activation of the constraint rows as each law used them "
                "(continuous: h of eq. (33); pinv: binary; QP: active set).",
                "obstacle": "Distance of each robot body to the obstacle, with the margin "
                "(black) and the activation band above it (shaded).",
            }
            for kind in ("joints", "command", "task_error", "activations", "obstacle"):
                if kind in f:
                    b.append(Image(f"figures/{f[kind]}", f"{sp.name} {lv}: {kind}"))
                    b.append(Para(captions[kind]))
    b.append(Heading(2, "Compute time (measured on this machine)", "compute-time"))
    jobs, cpus = int(config["jobs"]), os.cpu_count() or 1
    load = config.get("load_average")
    b.append(
        Para(
            "The only numbers of this report that depend on the machine: the per-step "
            "compute time of the controller (building the stack and solving it), one BLAS "
            f"thread, each level apart. {jobs} run(s) went at a time on {cpus} core(s)"
            + (f", load average {load} when the report started" if load else "")
            + (
                ", beside the verification suite"
                if verify_info.get("status", "").startswith("ran") or "results" in verify_info
                else ""
            )
            + (
                ": **runs shared the cores, so these times may be inflated; for clean "
                "timings run with `--jobs 1` on an idle machine, or see the benchmarks.**"
                if jobs > 1 or (load and float(str(load).split(",")[0]) > 1.0)
                else "."
            )
        )
    )
    for lv in ("velocity", "torque"):
        if any(r.spec.level == lv for r in records):
            b.append(Heading(3, f"{lv} level"))
            b.append(timing_table(records, plan.solvers, lv))
    if "timing" in figures:
        b.append(Image(f"figures/{figures['timing']['timing']}", "compute time per step"))
    b.append(
        Para(
            "Distribution of the per-step compute time, per level and solver: compare "
            "ratios within this report. "
            + (
                f"Benchmarks of the solvers alone: [{_bench_link(outdir)}]({_bench_link(outdir)})."
                if _bench_link(outdir)
                else "No benchmark folder `reports/bench/` was found."
            )
        )
    )
    b += verification_blocks(outdir / "verify", outdir, verify_info)
    b.append(Heading(2, "Notes", "notes"))
    notes = [
        "Metric definitions: `contopt.sim.metrics` (jumps are the infinity norm of the "
        "command's change between consecutive control steps, including the steps where the "
        "target moves; `max_command_jump_outside_events` in metrics.csv leaves those out; "
        "the discontinuity is a step's change minus the median of its four neighbours' "
        "changes, outside those steps: a jump keeps its size, a smooth ramp's residual "
        "falls as the cube of the period, and the claims on jumps test it).",
        "Pictures: " + (gl.describe() if gl is not None else "not rendered") + ".",
        "Runs are cached in `runs/` by a hash of the scenario text, solver, level, duration "
        "and the simulation code: a run whose configuration has not changed is reused.",
    ]
    b.append(Bullets(notes))
    return b


def _preview_note(plan: Plan) -> list[Any]:
    """A warning above the claims when a run is time-scaled: the paper's claims are
    about the full-length experiments, a shortened run's verdicts are a preview."""
    scales = sorted({sp.duration_scale for sp in plan.scenarios if sp.duration_scale != 1})
    if not scales:
        return []
    shown = ", ".join(f"{s:g}" for s in scales)
    return [
        Para(
            f"**Preview.** Runs of this report are shortened (time scale {shown}): the "
            "verdicts below are a preview, not the paper's claims tested. The claims are "
            "tested on the full-length experiments, with the paper's durations, forces "
            "and gains, by `contopt report` (time scale 1)."
        )
    ]


def _paper_section(made: dict[str, str]) -> list[Block]:
    """The paper's figures, one for one (:mod:`contopt.report.paper`)."""
    from contopt.report.claims import CLAIMS
    from contopt.report.paper import PAPER_FIGURES

    texts = {c.key: c.text for c in CLAIMS}
    out: list[Block] = [
        Heading(2, "The paper's figures", "paper-figures"),
        Para(
            "Each figure shows the quantity of the paper's panels for the continuous law "
            "(solid, circles), the pseudo-inverse (dashed, squares) and a hierarchical QP "
            "(dotted, triangles), overlaid, zoomed where the claim lives; events are marked "
            "with the times and forces applied in the run (time-scaled: see each scenario). "
            "PDF beside each PNG."
        ),
    ]
    for spec in PAPER_FIGURES:
        name = made.get(spec.key)
        if name is None:
            out.append(
                Para(f"{spec.paper}: not drawn (its scenario `{spec.scenario}` did not run).")
            )
            continue
        out.append(Image(f"figures/{name}", f"{spec.paper}: {spec.title}"))
        rows = "; ".join(f"\u201c{texts[k]}\u201d" for k in spec.claims if k in texts)
        out.append(
            Para(
                f"**{spec.paper}** of the paper: {spec.title} (`{spec.scenario}`, {spec.level} "
                f"level; [PDF](figures/{Path(name).with_suffix('.pdf').name})). Claim rows: {rows}."
            )
        )
    return out


def _revision(config: dict[str, Any]) -> str:
    """``abc1234`` or ``abc1234 + N modified files`` (``unknown`` outside git)."""
    git = config.get("git")
    if not git:
        return "unknown (not a git checkout)"
    short = str(git["commit"])[:7]
    n = int(git.get("modified_files") or 0)
    return f"`{short}`" + (f" with {n} modified file(s)" if n else " (clean)")


def _as_run(sp: Any) -> str:
    """The events and gains as the runs applied them, when the scenario is time-scaled
    (its description speaks of the full-length experiment)."""
    s = float(sp.duration_scale)
    if s == 1.0:
        return ""
    sc = sp.scenario.time_scaled(s)
    parts = [f"the target moves at t = {m.at:.2f} s" for m in sc.moves]
    parts += [
        f"a push of {float(sum(x * x for x in f.force)) ** 0.5:.0f} N on {f.body} from "
        f"{f.start:.2f} to {f.stop:.2f} s"
        for f in sc.forces
    ]
    text = (
        f" As run here (time scale {s:g}): task gains x{1 / s:.3g}, so velocity commands "
        f"and their jumps are {1 / s:.3g} times those of the full-length run (torques "
        f"{1 / s**2:.3g} times)"
    )
    return text + ("; " + "; ".join(parts) + "." if parts else ".")
