"""The page's section "Departures from the paper", generated from the scenario files.

Each scenario file may hold a ``[paper]`` table (:class:`~contopt.sim.scenario.PaperNotes`):
its measured departures from the paper, the explanation of claim rows by claim key (why
a row reads as it does: a row the continuous law fails, or one that differs from the
paper) and every search that chose part of its set-up, with its size. The section lists
them per scenario file of the report, so that none of it lives only in a TOML comment.

:func:`check_claim_keys` refuses a claim key that is not one of
:data:`~contopt.report.claims.CLAIMS` (the scenario reader, a lower layer, checks the
table's form but cannot know the claims).
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from typing import Any

from contopt.exceptions import ScenarioError
from contopt.report.claims import CLAIMS, Claim
from contopt.report.write import Block, Bullets, Heading, Para, anchor
from contopt.sim.scenario import Scenario, Search

#: The section's anchor (the same as GitHub's for its Markdown heading).
ANCHOR = anchor("departures from the paper")


def check_claim_keys(sc: Scenario) -> None:
    """Refuse a ``[paper]`` claim key of ``sc`` that names no claim.

    Raises
    ------
    ScenarioError
        Naming the file, the key (``paper.explanations.<key>`` or
        ``paper.departures[i].claims``) and the claim keys expected.
    """
    known = {c.key for c in CLAIMS}
    where = sc.source or sc.name
    fields = [(f"paper.explanations.{k}", k) for k in sc.paper.explanations]
    fields += [
        (f"paper.departures[{i}].claims", k)
        for i, d in enumerate(sc.paper.departures)
        for k in d.claims
    ]
    for name, key in fields:
        if key not in known:
            raise ScenarioError(
                f"{where}: {name}: expected a claim key of contopt.report.claims "
                f"({', '.join(sorted(known))}), got {key!r}"
            )


def _claims() -> dict[str, Claim]:
    return {c.key: c for c in CLAIMS}


def _claim_label(c: Claim | None, key: str, own: str) -> str:
    if c is None:
        return f"`{key}`"
    base = c.scenario.partition(":")[0]
    where = "" if base == own else f"; a claim of `{c.scenario}`"
    return f"\u201c{c.text}\u201d ({c.figure}, `{c.key}`{where})"


def _size(s: Search) -> str:
    return f"**{s.describe()}**"


def _files(scenarios: Iterable[tuple[str, Scenario]]) -> list[tuple[Scenario, list[str]]]:
    """One entry per scenario file (its variants of the report together), in order."""
    out: dict[str, tuple[Scenario, list[str]]] = {}
    for name, sc in scenarios:
        key = sc.source or sc.name
        out.setdefault(key, (sc, []))[1].append(name)
    return list(out.values())


def totals(scenarios: Iterable[Scenario]) -> dict[str, int]:
    """The recorded sizes of every search of ``scenarios``, summed per unit."""
    out: dict[str, int] = {}
    for sc in scenarios:
        for s in sc.paper.searches:
            if s.size is not None:
                out[s.unit] = out.get(s.unit, 0) + s.size
    return out


def section(scenarios: Sequence[tuple[str, Any]]) -> list[Block]:
    """The section for the report's scenarios, ``(name as run, Scenario)`` pairs
    (the variants of one file, ``exp2`` and ``exp2:limits_priority=bottom``, share
    its entry)."""
    files = _files(scenarios)
    claims = _claims()
    out: list[Block] = [
        Heading(2, "Departures from the paper", ANCHOR),
        Para(
            "Generated from the `[paper]` table of each scenario file: every departure "
            "from the paper measured on the scenario, why claim rows read as they do "
            "(every row the continuous law fails or that differs from the paper), and every "
            "search that chose part of a set-up, with how many configurations or "
            "simulations it tried (one-off scripts, not kept in the repository)."
        ),
    ]
    with_notes = [(sc, names) for sc, names in files if sc.paper]
    sums = totals(sc for sc, _ in with_notes)
    if sums:
        out.append(
            Para(
                "The set-ups of this report were chosen by searches of "
                + " and ".join(f"{n} {unit}" for unit, n in sorted(sums.items()))
                + " in all"
                + (
                    " (and searches whose size was not recorded)."
                    if any(s.size is None for sc, _ in with_notes for s in sc.paper.searches)
                    else "."
                )
            )
        )
    for sc, names in with_notes:
        title = sc.name
        if names != [sc.name]:
            title += " (as run: " + ", ".join(f"`{n}`" for n in names) + ")"
        out.append(Heading(3, title, anchor(f"departures {sc.name}")))
        notes = sc.paper
        if notes.departures:
            out.append(Para("**Departures**"))
            items = []
            for d in notes.departures:
                rows = "; ".join(_claim_label(claims.get(k), k, sc.name) for k in d.claims)
                items.append(d.text + (f" Claim rows: {rows}." if rows else ""))
            out.append(Bullets(items))
        if notes.explanations:
            out.append(Para("**Claim rows**"))
            out.append(
                Bullets(
                    [
                        f"{_claim_label(claims.get(k), k, sc.name)}: {text}"
                        for k, text in notes.explanations.items()
                    ]
                )
            )
        if notes.searches:
            out.append(Para("**Searches that chose the set-up**"))
            out.append(Bullets([f"{_size(s)}: {s.what}" for s in notes.searches]))
    bare = [names[0] for sc, names in files if not sc.paper]
    if bare:
        out.append(
            Para(
                "No `[paper]` table (no departure, explanation or search recorded): "
                + ", ".join(f"`{n}`" for n in bare)
                + "."
            )
        )
    return out
