"""The ``[paper]`` table of the scenario files and the page's "Departures from the paper".

The table is read and checked by the scenario reader (form, types, a departure naming
a claim needs its explanation), its claim keys by the report
(:func:`contopt.report.departures.check_claim_keys`, from ``make_plan``); the section is
generated from it for the report's scenarios. No run is made here: the section is built
from the scenario files alone (the report's own page is checked in test_report.py, on
its module fixture).
"""

from __future__ import annotations

import csv
import dataclasses
from pathlib import Path
from typing import Any

import pytest

from contopt.exceptions import ScenarioError
from contopt.report.build import make_plan
from contopt.report.claims import CLAIMS, applies, judge
from contopt.report.departures import ANCHOR, check_claim_keys, section
from contopt.report.write import _html_inline, to_html, to_markdown
from contopt.sim.scenario import PaperNotes, list_scenarios, load_scenario, parse_scenario

ROOT = Path(__file__).resolve().parents[1]
BASE = 'duration = 1.0\nq0 = "neutral"\n[[stack]]\nkind = "posture"\ngain = 1.0\n'
GOOD = (
    BASE
    + """
[paper]
departures = [
  "a plain departure, 1.5 deg",
  { text = "one with a row", claims = ["exp1-chatter"] },
]
[paper.explanations]
exp1-chatter = \"\"\"why the row
  reads so\"\"\"
[[paper.searches]]
what = "postures screened"
size = 12
unit = "configurations"
[[paper.searches]]
what = "a gain tried"
"""
)


def _builtin() -> list[tuple[str, Any]]:
    return [(n, load_scenario(n)) for n in list_scenarios()]


def test_the_paper_table_is_read_onto_the_scenario() -> None:
    sc = parse_scenario(GOOD, source="good.toml")
    p = sc.paper
    assert [d.text for d in p.departures] == ["a plain departure, 1.5 deg", "one with a row"]
    assert p.departures[1].claims == ("exp1-chatter",)
    assert p.explanations == {"exp1-chatter": "why the row reads so"}
    assert [(s.what, s.size, s.unit) for s in p.searches] == [
        ("postures screened", 12, "configurations"),
        ("a gain tried", None, ""),
    ]
    assert p.searches[1].describe() == "size not recorded"
    # kept by the variants of the scenario
    assert sc.time_scaled(0.5).paper == p and sc.with_options(damping=0.1).paper == p
    bare = parse_scenario(BASE)
    assert bare.paper == PaperNotes() and not bare.paper


@pytest.mark.parametrize(
    ("table", "field", "expected"),
    [
        ("[paper]\nfoo = 1\n", "paper.foo", "unknown field"),
        ("paper = 3\n", "paper", "a table"),
        ('[paper]\ndepartures = "x"\n', "paper.departures", "a list"),
        ("[paper]\ndepartures = [1]\n", "paper.departures[0]", "a string or"),
        ('[paper]\ndepartures = [""]\n', "paper.departures[0]", "non-empty string"),
        ("[paper]\ndepartures = [{claims = []}]\n", "paper.departures[0].text", "string"),
        ('[paper]\ndepartures = [{text = "a", row = 1}]\n', "departures[0].row", "unknown"),
        ('[paper]\ndepartures = [{text = "a", claims = "exp1-task"}]\n', "claims", "a list"),
        (
            '[paper]\ndepartures = [{text = "a", claims = ["exp1-task"]}]\n',
            "paper.departures[0].claims[0]",
            "paper.explanations",
        ),
        ("[paper]\nexplanations = [1]\n", "paper.explanations", "a table"),
        ("[paper.explanations]\nexp1-task = 3\n", "paper.explanations.exp1-task", "string"),
        ("[paper]\nsearches = {what = 'a'}\n", "paper.searches", "a list"),
        ("[paper]\nsearches = [1]\n", "paper.searches[0]", "a table"),
        ("[[paper.searches]]\nsize = 3\nunit = 'simulations'\n", "searches[0].what", "string"),
        ("[[paper.searches]]\nwhat = 'a'\nsize = 1.5\nunit = 'simulations'\n", "size", "integer"),
        ("[[paper.searches]]\nwhat = 'a'\nsize = true\nunit = 'simulations'\n", "size", "integer"),
        ("[[paper.searches]]\nwhat = 'a'\nsize = 0\nunit = 'simulations'\n", "size", ">= 1"),
        ("[[paper.searches]]\nwhat = 'a'\nsize = 3\n", "paper.searches[0].unit", "one of"),
        ("[[paper.searches]]\nwhat = 'a'\nsize = 3\nunit = 'runs'\n", "unit", "simulations"),
        ("[[paper.searches]]\nwhat = 'a'\nlabel = 'b'\n", "searches[0].label", "unknown"),
    ],
)
def test_a_bad_paper_table_names_the_field(
    tmp_path: Path, table: str, field: str, expected: str
) -> None:
    path = tmp_path / "bad.toml"
    # top-level keys before the stack's tables: a bare `paper = 3` must stay top-level
    path.write_text(table + BASE if table.startswith("paper =") else BASE + table)
    with pytest.raises(ScenarioError) as info:
        load_scenario(path)
    msg = str(info.value)
    assert str(path) in msg and field in msg and expected in msg, msg
    assert "expected" in msg and "\n" not in msg


@pytest.mark.parametrize(
    ("table", "field"),
    [
        ("[paper.explanations]\nno-such-claim = 'x'\n", "paper.explanations.no-such-claim"),
        ("[paper.explanations]\nexp1-Task = 'x'\n", "paper.explanations.exp1-Task"),
    ],
)
def test_an_unknown_claim_key_is_refused_by_the_report(
    tmp_path: Path, table: str, field: str
) -> None:
    path = tmp_path / "mine.toml"
    path.write_text(BASE + table)
    sc = load_scenario(path)  # the form is right: the reader cannot know the claims
    with pytest.raises(ScenarioError) as info:
        check_claim_keys(sc)
    msg = str(info.value)
    assert str(path) in msg and field in msg and "exp1-task" in msg, msg
    with pytest.raises(ScenarioError, match="expected a claim key"):
        make_plan([str(path)], ["continuous"], ["velocity"], quick=True)


def test_a_departure_naming_an_unknown_claim_is_refused() -> None:
    sc = parse_scenario(GOOD, source="good.toml")
    bad = dataclasses.replace(sc.paper.departures[1], claims=("nope",))
    notes = dataclasses.replace(sc.paper, departures=(bad,))
    with pytest.raises(ScenarioError, match=r"paper\.departures\[0\]\.claims.*'nope'"):
        check_claim_keys(dataclasses.replace(sc, paper=notes))


def test_the_builtin_claim_keys_are_claims() -> None:
    for _, sc in _builtin():
        check_claim_keys(sc)


def test_every_builtin_departure_explanation_and_search_is_on_the_section() -> None:
    scs = _builtin()
    blocks = section(scs)
    md, page = to_markdown(blocks), to_html(blocks, "t")
    assert f'id="{ANCHOR}"' in page and "## Departures from the paper" in md
    with_departures = [n for n, sc in scs if sc.paper.departures]
    assert {"exp2", "force", "puma_force"} <= set(with_departures)
    claims = {c.key: c for c in CLAIMS}
    for _, sc in scs:
        for d in sc.paper.departures:
            assert d.text in md and _html_inline(d.text) in page
        for key, text in sc.paper.explanations.items():
            assert text in md and _html_inline(text) in page
            assert claims[key].text in md
        for s in sc.paper.searches:
            assert f"**{s.describe()}**: {s.what}" in md
    # the sizes of the PUMA searches, as measured
    assert "**1774 configurations**" in md and "**1180 simulations**" in md
    assert "**1040 simulations**" in md
    # a scenario without the table is named as such, not left out silently
    assert "`reach`" in md.split("No `[paper]` table")[1]


def test_variants_of_one_file_share_its_entry() -> None:
    exp2 = load_scenario("exp2")
    bottom = load_scenario("exp2:limits_priority='bottom'")
    md = to_markdown(section([("exp2", exp2), ("exp2:limits_priority='bottom'", bottom)]))
    assert md.count("### exp2") == 1
    assert md.count(exp2.paper.departures[0].text) == 1


def test_a_departure_of_a_claim_the_paper_says_holds_is_explained() -> None:
    """Every claim row a scenario file declares departed from, where the paper says the
    continuous law meets the claim, has its explanation in that file."""
    claims = {c.key: c for c in CLAIMS}
    declared = 0
    for name, sc in _builtin():
        for d in sc.paper.departures:
            for key in d.claims:
                if claims[key].paper.get("continuous"):
                    declared += 1
                    assert key in sc.paper.explanations, (name, key)
    assert declared  # puma-takeover, force-band, force-locked, ...


def _csv_value(v: str) -> Any:
    if v == "":
        return None
    if v in ("true", "false"):
        return v == "true"
    try:
        return float(v)
    except ValueError:
        return v


def test_the_committed_example_rows_that_differ_for_continuous_are_explained() -> None:
    """On the committed example report's metrics, every claim read from the metrics
    alone whose continuous verdict differs from the paper's has its explanation in the
    scenario file (exp2-jerky at the quick scale, for one)."""
    path = ROOT / "reports" / "example" / "metrics.csv"
    if not path.is_file():
        pytest.skip("no committed example report")
    with path.open() as fh:
        rows = [r for r in csv.DictReader(fh) if r["solver"] == "continuous"]
    checked = 0
    for r in rows:
        m = {k: _csv_value(v) for k, v in r.items()}
        for c in CLAIMS:
            if c.needs_trace or c.requires is not None or "continuous" not in c.paper:
                continue
            if c.level != r["level"] or not applies(c, r["scenario"]):
                continue
            v = judge(c, m, None, float(m.get("time_scale") or 1.0))
            checked += 1
            if v.holds is not None and v.holds != c.paper["continuous"]:
                sc = load_scenario(r["scenario"].partition(":")[0])
                assert c.key in sc.paper.explanations, (r["scenario"], c.key, v)
    assert checked
