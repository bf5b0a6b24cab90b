"""docs/REPORT.md from the studies' result files (galopp.studies, galopp.figures): per study the
setting, the command, a table, the figure and one sentence on whether the paper's finding
holds here, with the numbers. A missing result (a study's table.json, a cell of its grid, a
figure, a trajectory figure) makes it fail with a message naming each one and write nothing.
It reads only OUT/<study>/table.json and the figures' files, so it runs on the curated
docs/results/studies as on a suite's own folder.

    python3 -m galopp.report [--out docs/results/studies] [--report docs/REPORT.md] [--readmes]
                             [--only NAME[,NAME]] [--seeds 1[,2]] [--seeds NAME=1 ...]   # or: galopp report ...

A last section reports a generalist's zero-shot evaluation (galopp.generalist) where
--generalist DIR (default docs/results/generalist) holds its generalist.json files and figure.png
(python3 -m galopp.figures generalist DIR --out DIR/figure), with DIR/render/ shown if present.

--readmes also writes each study's section as OUT/<study>/README.md (its links relative to it).
Each file is written atomically (galopp.files); one that cannot be written ends the command with
one line naming it, exit status 2.

--seeds reports only those training seeds of every study that trains (a suite half-way
through its seeds: the complete seeds alone); --seeds NAME=S (repeatable) sets study NAME's
over it, e.g. `--seeds 1,2 --seeds team=1`. A cell of a named seed that is missing still
fails. Draw the figures with the same --seeds (python3 -m galopp.figures studies).

Comparisons use GALOPP's argmax policy (the paper's evaluation). "x -> y: +3.1% R_avg" is the
change of R_avg from x to y relative to |R_avg(x)| (positive: y is better, R_avg is negative);
it is set against the standard error of the difference, sqrt(se_x^2 + se_y^2), with each se
as in studies.Agg (between seeds, or between episodes where that is larger). A change of
at least 2 standard errors counts as significant, below it as marginal.
"""
from __future__ import annotations

import argparse
import math
import os
import sys
from dataclasses import dataclass
from pathlib import Path

from . import files, studies

SIGNIFICANT = 2.0
NAMES = {"galopp": "GALOPP argmax", "galopp-sampled": "GALOPP sampled", "gs": "GS", "rsec": "RSEC", "rs": "RS"}


class Missing(Exception):
    pass


@dataclass
class Change:
    a: str
    b: str
    gain_pct: float
    z: float

    @property
    def significant(self) -> bool:
        return self.z >= SIGNIFICANT

    @property
    def marginal(self) -> bool:
        return abs(self.z) < SIGNIFICANT

    def words(self) -> str:
        z = abs(self.z)
        if z < 1:
            se = "within one standard error"
        elif z < SIGNIFICANT:
            se = "within two standard errors"
        else:
            se = f"{self.z:+.1f} standard errors"
        return f"{self.a} -> {self.b}: {self.gain_pct:+.1f}% R_avg ({se})"


def change(r: dict, a: str, b: str, policy: str = "galopp", pa: str | None = None, names=None) -> Change:
    """The change of R_avg from (a, pa) to (b, policy): relative to |R_avg(a)|, and in
    standard errors of the difference."""
    pa = pa or policy
    for key in ((a, pa), (b, policy)):
        if key not in r:
            raise Missing(f"{key[0]} {key[1]}")
    A, B = r[(a, pa)], r[(b, policy)]
    se = math.hypot(A.se, B.se)
    diff = B.mean - A.mean
    z = diff / se if se > 0 else (math.inf if diff > 0 else -math.inf if diff < 0 else 0.0)
    names = names or {}
    return Change(names.get(a, a), names.get(b, b), 100 * diff / abs(A.mean) if A.mean else 0.0, z)


def verdict(parts: list[bool]) -> str:
    if all(parts):
        return "holds"
    if any(parts):
        return "partly holds"
    return "does not hold"


# ---- the findings, one function per study: (verdict, sentence) ------------------------------

def finding_comm_range(doc):
    r = studies.aggregate(doc)
    n = {f"rho{x}": f"rho {x}" for x in (10, 15, 20, 25, 30)}
    low = [change(r, "rho10", "rho20", names=n), change(r, "rho15", "rho20", names=n)]
    high = [change(r, "rho20", "rho25", names=n), change(r, "rho25", "rho30", names=n)]
    v = verdict([all(c.significant for c in low), all(c.marginal for c in high)])
    return v, ("; ".join(c.words() for c in low + high) +
               f": the finding {v} (the paper: 10 and 15 fail, 20 improves significantly, above 20 the gain is marginal).")


def finding_sensing_range(doc):
    r = studies.aggregate(doc)
    n = {f"l{x}": f"l {x}" for x in (5, 6, 7)}
    a, b = change(r, "l5", "l6", names=n), change(r, "l6", "l7", names=n)
    v = verdict([a.significant, b.gain_pct < a.gain_pct])
    return v, f"{a.words()}; {b.words()}: the finding {v} (the paper: 5 -> 6 significant, 6 -> 7 smaller)."


def finding_team(doc):
    r = studies.aggregate(doc)
    n = {f"N{a}K{k}": f"N {a} K {k}" for a in range(2, 6) for k in range(1, a + 1)}
    grow = [change(r, f"N{a}K1", f"N{a + 1}K1", names=n) for a in (2, 3)]
    last = change(r, "N4K1", "N5K1", names=n)
    two = change(r, "N2K1", "N2K2", names=n)
    more = [change(r, f"N{a}K{k}", f"N{a}K{k + 1}", names=n) for a in (3, 4, 5) for k in range(1, a)]
    parts = [all(c.significant for c in grow), last.marginal, two.significant, all(c.marginal for c in more)]
    v = verdict(parts)
    sig_more = [c for c in more if not c.marginal]
    return v, ("with one anchor " + "; ".join(c.words() for c in grow + [last]) + f"; at N = 2 {two.words()}; "
               f"at N = 3..5, {len(more) - len(sig_more)} of {len(more)} steps K -> K + 1 are marginal"
               + (f" (not: {'; '.join(c.words() for c in sig_more)})" if sig_more else "")
               + f": the finding {v} (the paper: R_avg improves with N, 4 -> 5 marginal; two anchors beat one at "
                 f"N = 2; more anchors marginal at N = 3..5).")


def finding_obstacle_density(doc):
    r = studies.aggregate(doc)
    d = studies.aggregate(doc, "disconnection_pct")
    low, high = ["d05", "d10", "d15"], ["d20", "d25", "d30"]
    for c in low + high:
        for agg in (r, d):
            if (c, "galopp") not in agg:
                raise Missing(f"{c} galopp")
    mean = lambda agg, cs: sum(agg[(c, "galopp")].mean for c in cs) / len(cs)  # noqa: E731
    disc_low = [d[(c, "galopp")].mean for c in low]
    r_low, r_high = mean(r, low), mean(r, high)
    d_low, d_high = mean(d, low), mean(d, high)
    parts = [all(x < 10 for x in disc_low), r_high < r_low, d_high < d_low]
    v = verdict(parts)
    return v, (f"disconnection at 5/10/15%: {' / '.join(f'{x:.1f}%' for x in disc_low)} (paper: < 10%); "
               f"mean R_avg 20-30% vs 5-15%: {r_high:,.0f} vs {r_low:,.0f} "
               f"({100 * (r_high - r_low) / abs(r_low):+.1f}%); mean disconnection 20-30% vs 5-15%: "
               f"{d_high:.1f}% vs {d_low:.1f}%: the finding {v} (the paper: 5-15% good with < 10% disconnection, "
               f"20-30% worse R_avg but fewer disconnections).")


def finding_map_sharing(doc):
    r = studies.aggregate(doc)
    c = change(r, "decentralized", "centralized")
    better = c.gain_pct > 0
    v = verdict([better, c.marginal])
    return v, (f"{c.words()}: centralized is {'ahead' if better else 'not ahead'} and the two are "
               f"{'statistically similar' if c.marginal else 'significantly apart'}: the finding {v} "
               f"(the paper: centralized marginally better, statistically similar).")


def finding_baselines(doc):
    r = studies.aggregate(doc)
    maps = [c["label"] for c in doc["configurations"]]
    beats, gs_best, texts = [], [], []
    for m in maps:
        cs = [change(r, m, m, "galopp", pa=b, names={m: NAMES[b]}) for b in ("rs", "rsec", "gs")]
        for x in cs:
            x.b = "GALOPP"
        beats.append(all(x.significant for x in cs))
        g = [r[(m, b)].mean for b in ("rs", "rsec", "gs") if (m, b) in r]
        gs_best.append(len(g) == 3 and g[2] == max(g))
        texts.append(f"{m}: " + ", ".join(x.words().replace(" R_avg", "") for x in cs))
    v = verdict([all(beats), all(gs_best)])
    return v, ("; ".join(texts) + f". GALOPP beats all three by >= 2 standard errors on {sum(beats)} of {len(maps)} "
               f"maps; GS is the best baseline on {sum(gs_best)} of {len(maps)}: the finding {v} "
               f"(the paper: GALOPP beats RS, RSEC and GS; GS is the best baseline).")


def finding_trajectories(doc):
    rows = doc["rows"]
    texts, two_room = [], None
    for m in doc["maps"]:
        rs = [r for r in rows if r["map"] == m["map"]]
        desc = ", ".join(f"{r['role']} {r['agent']} {100 * r[r['top_region']]:.0f}% {r['top_region']}" for r in rs)
        tops = [r["top_region"] for r in rs]
        texts.append(f"{m['map']}: {desc} ({len(set(tops))} distinct regions for {len(rs)} agents)")
        if m["map"] == "two_room":
            anchors = [r for r in rs if r["role"] == "anchor"]
            aux = [r for r in rs if r["role"] == "auxiliary"]
            two_room = (all(r["top_region"] == "corridor" for r in anchors)
                        and {r["top_region"] for r in aux} == {"left room", "right room"})
    if two_room is None:
        raise Missing("trajectories two_room")
    v = "holds" if two_room else "does not hold"
    return v, ("; ".join(texts) + f". On two_room the finding {v} (the paper: the anchor holds the corridor while the "
               f"auxiliaries take the rooms); on open_room and four_room the split is described, the paper gives "
               f"no measure.")


FINDINGS = {"comm_range": finding_comm_range, "sensing_range": finding_sensing_range, "team": finding_team,
            "obstacle_density": finding_obstacle_density, "map_sharing": finding_map_sharing,
            "baselines": finding_baselines, "trajectories": finding_trajectories}


# ---- tables ---------------------------------------------------------------------------------

def fmt_agg(a) -> str:
    return "-" if a is None else f"{a.mean:,.0f} ± {a.se:,.0f}"


def study_table(doc) -> list[str]:
    r = studies.aggregate(doc)
    d = studies.aggregate(doc, "disconnection_pct")
    ms = studies.aggregate(doc, "mean_staleness")
    pols = studies.POLICIES
    head = ["configuration"] + [f"{NAMES[p]} R_avg ± SE" for p in pols] + \
           ["GALOPP disconn. %", "GS disconn. %", "GALOPP mean staleness", "GS mean staleness"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for c in doc["configurations"]:
        lab = c["label"]
        cells = [lab] + [fmt_agg(r.get((lab, p))) for p in pols]
        cells += [f"{d[(lab, p)].mean:.1f}" if (lab, p) in d else "-" for p in ("galopp", "gs")]
        cells += [f"{ms[(lab, p)].mean:.2f}" if (lab, p) in ms else "-" for p in ("galopp", "gs")]
        lines.append("| " + " | ".join(cells) + " |")
    return lines


def trajectories_table(doc) -> list[str]:
    regions = list(dict.fromkeys(x for m in doc["maps"] for x in m["regions"]))
    head = ["map", "agent", "role"] + [f"{x} %" for x in regions] + ["top region"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in doc["rows"]:
        cells = [r["map"], str(r["agent"]), r["role"]]
        cells += [f"{100 * r[x]:.0f}" if isinstance(r.get(x), (int, float)) else "" for x in regions]
        cells.append(r["top_region"])
        lines.append("| " + " | ".join(cells) + " |")
    return lines


def selected(only: list[str] | None) -> list:
    """The studies named by --only (all seven without it), in the suite's order."""
    if not only:
        return list(studies.STUDIES)
    for n in only:
        if n not in studies.BY_NAME:
            raise Missing(f"--only {n}: no such study (studies: {', '.join(studies.BY_NAME)})")
    return [st for st in studies.STUDIES if st.name in only]


def budget(doc) -> str:
    """A study's training budget in words, from its --set total_env_steps (else the configs')."""
    for s in doc.get("sets", []):
        k, _, v = s.partition("=")
        if k == "total_env_steps":
            return f"{float(v) / 1e6:g}M env-steps per training"
    if not doc.get("configurations"):
        return "no training: it renders a study-6 policy per map (seed 1)"
    return "the configs' own budget (30M env-steps per training on the maps)"


def check(out: Path, only: list[str] | None = None, seeds: dict | None = None) -> tuple[dict, list[str]]:
    """The studies' table.json and the names of every missing result."""
    docs, missing = {}, []
    for st in selected(only):
        p = out / st.name / "table.json"
        if not p.exists():
            missing.append(f"{p} (run python3 -m galopp.studies --only {st.name})")
            continue
        doc = studies.load_table(p, studies.seeds_for(seeds, st.name))
        docs[st.name] = doc
        if st.configurations:
            missing += [f"{st.name}: cell {m}" for m in studies.check_table(doc)]
        else:
            have = {m["map"] for m in doc.get("maps", [])}
            want = [c.label for c in studies.BY_NAME[studies.TRAJECTORY_SOURCE].configurations]
            missing += [f"{st.name}: map {m}" for m in want if m not in have]
            missing += [f"{out / st.name / m / 'trajectory.png'}" for m in sorted(have)
                        if not (out / st.name / m / "trajectory.png").exists()]
        missing += [f"{st.name}: {m}" for m in doc.get("missing", [])]
        for f in ["figure.png"] + (["curves.png"] if st.configurations else []):
            if not (out / st.name / f).exists():
                missing.append(f"{out / st.name / f} (run python3 -m galopp.figures studies)")
    return docs, sorted(set(missing))


def shown(path: Path) -> str:
    """A path as the report's command line shows it: relative to the working directory when
    inside it (the repository root, where the README's commands run), else as given."""
    try:
        return str(path.resolve().relative_to(Path.cwd().resolve()))
    except ValueError:
        return str(path)


def section(st, doc: dict, d: Path, rel) -> list[str]:
    """A study's section below its heading: setting, command, table, figures, finding. rel
    turns a path into the link from the page the section goes on."""
    v, sentence = FINDINGS[st.name](doc)
    sec = [f"- Setting: {doc['setting']}.",
           f"- Seeds: {', '.join(map(str, doc['seeds']))}; budget: {budget(doc)}; results: "
           + ("this folder." if rel(d) == "." else f"`{rel(d)}/`."),
           f"- The paper: {doc['paper_finding']}."]
    if st.configurations and len(doc["seeds"]) == 1:
        sec += ["- One training per cell: ± is over its evaluation episodes only, not over trainings, so "
                "\"significant\" here says the two policies differ, not that another seed's would."]
    sec += [""]
    cmd = doc.get("command") or f"python3 -m galopp.studies --only {st.name}"
    sec += ["The command (run again, it trains only the cells its folder lacks):", "", "```", cmd, "```", ""]
    sec += (study_table(doc) if st.configurations else trajectories_table(doc))
    sec += ["", f"Full table: [{rel(d / 'table.csv')}]({rel(d / 'table.csv')}).", ""]
    sec += [f"![{st.title}]({rel(d / 'figure.png')})", ""]
    if st.configurations:
        sec += [f"Learning curves: [curves.png]({rel(d / 'curves.png')}).", ""]
    else:
        for m in doc["maps"]:
            sec += [f"![{m['map']} trajectories]({rel(d / m['map'] / 'trajectory.png')})"]
            if (d / m["map"] / "episode.gif").exists():
                sec += [f"Render: [{m['map']}/episode.gif]({rel(d / m['map'] / 'episode.gif')})."]
            sec += [""]
    sec += [f"**Finding:** {sentence}", ""]
    return sec


def build(out: Path, report: Path, only: list[str] | None = None, seeds: dict | None = None,
          generalist: Path | None = None) -> str:
    """The report's text (build_all without the READMEs)."""
    return build_all(out, report, only, seeds, generalist)[0]


GENERALIST_TITLE = "Beyond the paper: one policy for unseen floor plans, and a planner"


def has_generalist(folder: Path | None) -> bool:
    return folder is not None and (any(folder.glob("generalist.json")) or any(folder.glob("*/generalist.json")))


def build_all(out: Path, report: Path, only: list[str] | None = None,
              seeds: dict | None = None, generalist: Path | None = None) -> tuple[str, dict[Path, str]]:
    """The report's text and {OUT/<study>/README.md: its text}; raises Missing naming every
    missing result. With a generalist folder that holds galopp.generalist's results, a last
    section on them (galopp.generalist.report_section; its figure.png is required)."""
    selection = selected(only)
    docs, missing = check(out, only, seeds)
    if missing:
        raise Missing("\n".join(missing))
    to_report = lambda p: os.path.relpath(p, report.parent)  # noqa: E731
    smoke = any(d.get("smoke") for d in docs.values())
    seed_args, seed_words = studies.describe_seeds(seeds)
    lines = ["# The paper's studies, reproduced with numbers", "",
             f"Generated by `python3 -m galopp.report --out {shown(out)}"
             + (f" {seed_args}" if seed_args else "")
             + f"` from the result files in `{to_report(out)}/` (its README.md: the cards, dates and commits); "
               "do not edit by hand.", ""]
    if only:
        lines += [f"**Partial report: only {', '.join(st.name for st in selection)}** "
                  f"(`--only`); the other studies are not in this report.", ""]
    if seeds:
        lines += [f"**{seed_words} only** (`--seeds`): "
                  "rows of other training seeds in the result files are left out of every table, figure "
                  "and verdict.", ""]
    if smoke:
        lines += ["**CPU SMOKE TEST.** These tables come from `galopp.studies --smoke`: a few hundred "
                  "env-steps of training, 50-step episodes, 4 evaluation episodes. The numbers test the pipeline; "
                  "they say nothing about the paper's findings, and neither do the verdicts below.", ""]
    lines += ["Protocol: each configuration is trained once per seed with the recipe (docs/TRAINING.md) and "
              "evaluated with the paper's protocol (the same seeded episodes for every policy: env seed 0). "
              "R_avg is the mean episode return (the sum over the episode of the team reward, negative; "
              "higher is better). ± is the standard error of the mean over seeds and episodes "
              "(`galopp.studies.Agg`); the figures' error bars are one standard deviation. Comparisons use "
              "GALOPP's argmax policy, as the paper does; a change of at least 2 standard errors counts as "
              "significant.", "",
              "| study | verdict |", "|---|---|"]
    sections, summary, readmes = [], [], {}
    for st in selection:
        i = studies.STUDIES.index(st) + 1
        doc = docs[st.name]
        d = out / st.name
        v, _ = FINDINGS[st.name](doc)
        summary.append(f"| {i}. {st.title} | {v} |")
        sections += [f"## {i}. {st.title}", ""] + section(st, doc, d, to_report)
        here = lambda p, d=d: os.path.relpath(p, d)  # noqa: E731
        readme = [f"# Study {i}: {st.title}", "",
                  f"Verdict: **{v}**. This is the study's section of "
                  f"[{shown(report)}]({os.path.relpath(report, d)}), generated from this folder "
                  "by `python3 -m galopp.report --readmes`; do not edit by hand.", ""]
        readmes[d / "README.md"] = "\n".join(readme + section(st, doc, d, here)).rstrip("\n") + "\n"
    if has_generalist(generalist) and not only:
        from . import generalist as gen
        if not (generalist / "figure.png").exists():
            raise Missing(f"{generalist / 'figure.png'} (run python3 -m galopp.figures generalist {generalist} "
                          f"--out {generalist / 'figure'})")
        v, body = gen.report_section(generalist, to_report)
        i = len(studies.STUDIES) + 1
        summary.append(f"| {i}. {GENERALIST_TITLE} | target {v} |")
        sections += [f"## {i}. {GENERALIST_TITLE}", ""] + body
    lines += summary + [""] + sections
    return "\n".join(lines), readmes


@files.exit_on_write_error("report")
def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m galopp.report", description=__doc__.split("\n")[0],
                                 epilog="\n".join(__doc__.split("\n")[1:]),
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", default="docs/results/studies", help="the studies' results folder (default %(default)s)")
    ap.add_argument("--report", default="docs/REPORT.md", help="the report to write (default %(default)s)")
    ap.add_argument("--readmes", action="store_true", help="also write OUT/<study>/README.md")
    ap.add_argument("--generalist", default="docs/results/generalist",
                    help="galopp.generalist's results for the last section, where the folder holds them "
                         "(default %(default)s; '' for none)")
    ap.add_argument("--only", default="", help="comma-separated studies: a partial report of these alone")
    ap.add_argument("--seeds", type=studies.parse_seed_choice, action="append", default=None,
                    help="only these training seeds, e.g. 1 or 1,2 (default: all); NAME=1 for study NAME "
                         "alone (repeatable)")
    a = ap.parse_args(argv)
    report = Path(a.report)
    try:
        text, readmes = build_all(Path(a.out), report, [n for n in a.only.split(",") if n] or None,
                                  studies.seed_choice(a.seeds), Path(a.generalist) if a.generalist else None)
    except Missing as e:
        print("report: missing results, nothing written:\n" + "\n".join(f"  {m}" for m in str(e).splitlines()),
              file=sys.stderr)
        return 1
    files.make_directories(report.parent)
    for path, body in [(report, text + "\n")] + (sorted(readmes.items()) if a.readmes else []):
        files.atomic_write_text(path, body)
        print(f"report: wrote {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
