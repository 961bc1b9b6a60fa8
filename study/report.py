"""The claims report: each claim's outcomes and margins across the configurations (Markdown, a
PNG of the margins, strict JSON), the paper's values printed beside ours."""

from __future__ import annotations

import dataclasses
import math
from collections import Counter
from pathlib import Path

import numpy as np

from smarobot.cosim.results import Batch, atomic_write, pyplot, save_figure, versions, write_json

from .claims import COUNTED, OUTCOMES, Claim, evaluate
from .claims_study import ClaimsStudy
from .health import CHECKS, HealthCriteria


def _quantiles(values) -> dict:
    v = np.array([x for x in values if x is not None and math.isfinite(x)])
    out = {"n_finite": int(len(v)), "n_infinite": int(sum(1 for x in values if x is not None and math.isinf(x)))}
    if len(v):
        q = np.quantile(v, [0.0, 0.05, 0.5, 0.95, 1.0])
        out.update({"min": q[0], "p05": q[1], "median": q[2], "p95": q[3], "max": q[4]})
    return out


def summary(st: ClaimsStudy) -> dict:
    """Per claim: outcome counts (holds, ties, fails, not counted, errors) and fractions, the margin's
    distribution where counted, each comparison's verdicts; per study and controller: the fraction
    healthy and of each check."""
    claims = {}
    for c in st.claims:
        evals = [evaluate(c, r[c.study]) for r in st.results]
        counts = {o: sum(e["outcome"] == o for e in evals) for o in OUTCOMES}
        # who keeps it from being counted: each baseline, in how many configurations it was unhealthy or marginal
        by = Counter(ctrl for e in evals if e["outcome"] in ("unhealthy", "marginal")
                     for ctrl in e["unhealthy"] + e.get("marginal", []))
        counted = sum(counts[o] for o in COUNTED)
        sick_proposed = {o: sum(e["outcome"] == o and e["proposed_healthy"] is False for e in evals)
                         for o in COUNTED}
        labels = [lab for e in evals for lab, _, _ in e["comparisons"]]
        per = {}
        for lab in dict.fromkeys(labels):
            vs = [v for e in evals if e["outcome"] in COUNTED for l2, _, v in e["comparisons"] if l2 == lab]
            per[lab] = {"holds": vs.count("holds"), "ties": vs.count("tie"), "fails": vs.count("fails"),
                        "counted": len(vs)}
        nom = evaluate(c, st.nominal[c.study])
        claims[c.id] = {
            "figure": c.figure, "statement": c.statement, "study": c.study, "controllers": list(c.controllers),
            "unit": c.unit, "counts": counts, "n": len(evals), "proposed_unhealthy": sick_proposed,
            "not_counted_by": {ctrl: by[ctrl] for ctrl in c.controllers if by[ctrl]},
            "fraction_holds": counts["holds"] / len(evals) if evals else math.nan,
            "fraction_holds_where_counted": counts["holds"] / counted if counted else math.nan,
            "margin": _quantiles([e["margin"] for e in evals if e["outcome"] in COUNTED]),
            "comparisons": per,
            "per_configuration": [{"outcome": e["outcome"], "margin": e["margin"], "comparisons": e["comparisons"],
                                   "unhealthy": e["unhealthy"], "marginal": e.get("marginal", []),
                                   "proposed_healthy": e["proposed_healthy"],
                                   **({"error": e["error"]} if "error" in e else {})} for e in evals],
            "nominal": nom,
        }
    health_table = {}
    for k in st.studies:
        rows = {}
        for r in st.results:
            for ctrl, s in r[k].get("runs", {}).items():
                row = rows.setdefault(ctrl, {"n": 0, "healthy": 0, "marginal": 0, **{ch: 0 for ch in CHECKS}})
                row["n"] += 1
                row["healthy"] += bool(s["health"]["healthy"])
                row["marginal"] += bool(s["health"]["healthy"] and s["health"].get("marginal"))
                for ch in CHECKS:
                    row[ch] += bool(s["health"]["checks"][ch])
        errors = sum("error" in r[k] for r in st.results)
        health_table[k] = {"controllers": rows, "errors": errors}
    return {"claims": claims, "health": health_table}


def not_counted_by(claim_summary: dict) -> str:
    """': tde 162, pi 3': the baselines that kept a claim from being counted, with the number of
    configurations in which each was unhealthy or marginal ('' when every configuration counted)."""
    by = claim_summary["not_counted_by"]
    return (": " + ", ".join(f"{ctrl} {n}" for ctrl, n in by.items())) if by else ""


def _fmt(v, unit="") -> str:
    if v is None:
        return "-"
    if isinstance(v, float) and not math.isfinite(v):
        return "never" if v > 0 else str(v)
    return f"{v:.3g}{(' ' + unit) if unit and unit != '1' else ''}"


def _paper_comparisons(claim: Claim, paper: dict) -> list:
    """The claim's comparisons computed from the paper's own numbers, where it prints them."""
    runs = {}
    for metric, by_ctrl in paper.items():
        for ctrl, v in by_ctrl.items():
            runs.setdefault(ctrl, {"metrics": {}, "health": {"healthy": True}})["metrics"][metric] = v
    if not all(c in runs for c in claim.controllers):
        return []
    try:
        return claim.compare(runs)
    except (KeyError, TypeError, IndexError):
        return []


def report_markdown(st: ClaimsStudy, summ: dict) -> str:
    lines = [
        "# The paper's claims across the unknowns", "",
        f"{st.samples} configurations drawn with seed {st.seed} (numpy.random.default_rng), each running "
        f"{len(st.studies)} studies ({', '.join(st.studies)}): {st.samples * len(st.studies)} scenario runs plus "
        f"the nominal ones, in {st.wall_time:.0f} s on {st.workers} Dask worker(s); the position controllers "
        f"ran their {st.gains!r} gains (docs/controllers.md, Tuning).",
        "A claim is counted in a configuration only where every baseline it compares (TDE, PI) is healthy "
        "there (stable, no limit cycle, no sustained lag, settles, not pinned at a voltage limit: docs/claims.md) "
        "and not marginal (a hunting score or lag within the margin under its limit); an unhealthy baseline is "
        "never counted as a win. The proposed controller's health does not gate a claim (that "
        "would hide its failures); \"proposed unhealthy\" counts the holds, ties and fails in which it was. "
        "A comparison whose margin is inside its tie band (one ADC step of the reading where the metric is "
        "read, at least 0.1 mm) is a tie, counted apart from holds and fails.", "",
        "## Claims", "",
        "| claim | figure | statement | holds | ties | fails | "
        "not counted: a baseline unhealthy (marginal): by baseline | errors | "
        "holds where counted | proposed unhealthy (holds, ties, fails) | margin median [5 %, 95 %] |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for cid, c in summ["claims"].items():
        n, k, m = c["n"], c["counts"], c["margin"]
        where = _fmt(c["fraction_holds_where_counted"])
        margin = (f"{_fmt(m['median'])} [{_fmt(m['p05'])}, {_fmt(m['p95'])}] {c['unit']}" if m["n_finite"] else "-")
        if m["n_infinite"]:
            margin += f" ({m['n_infinite']} infinite)"
        lines.append(f"| {cid} | {c['figure']} | {c['statement']} | {k['holds']}/{n} ({100 * k['holds'] / n:.0f} %) | "
                     f"{k['ties']}/{n} | {k['fails']}/{n} | {k['unhealthy'] + k['marginal']}/{n} ({k['marginal']})"
                     f"{not_counted_by(c)} | "
                     f"{k['error']}/{n} | {where} | "
                     f"{', '.join(str(c['proposed_unhealthy'][o]) for o in COUNTED)} | {margin} |")
    lines += ["", "Per comparison (holds / ties / fails where counted):", ""]
    for cid, c in summ["claims"].items():
        parts = [f"{lab}: {p['holds']}/{p['ties']}/{p['fails']}" for lab, p in c["comparisons"].items()]
        lines.append(f"- {cid}: " + "; ".join(parts))
    lines += ["", "## Health", "",
              "Configurations in which each run is healthy (of those, marginal), and the fraction passing each "
              "check.", "",
              "| study | controller | healthy (marginal) | " + " | ".join(CHECKS) + " |",
              "|---|---|---|" + "---|" * len(CHECKS)]
    for k, h in summ["health"].items():
        for ctrl, row in h["controllers"].items():
            n = row["n"]
            lines.append(f"| {k} | {ctrl} | {row['healthy']}/{n} ({row['marginal']}) | " +
                         " | ".join(f"{row[ch] / n:.2f}" for ch in CHECKS) + " |")
        if h["errors"]:
            lines.append(f"| {k} | (runs that raised) | {h['errors']} | " + " | ".join("" for _ in CHECKS) + " |")
    lines += ["", "## The scenarios as written, beside the paper", "",
              "Our comparisons in the nominal configuration (the scenario files, cut to the studies' durations), "
              "with the paper's where it prints the numbers.", "",
              "| claim | comparison | ours | paper | outcome |", "|---|---|---|---|---|"]
    for c in st.claims:
        nom = summ["claims"][c.id]["nominal"]
        paper = {lab: m for lab, m, _ in _paper_comparisons(c, st.paper.get(c.study, {}))}
        for lab, m, verdict in nom["comparisons"]:
            lines.append(f"| {c.id} | {lab} | {_fmt(m, c.unit)} ({verdict}) | {_fmt(paper.get(lab), c.unit)} | "
                         f"{nom['outcome']}{(' (' + ', '.join(nom['unhealthy']) + ')') if nom['unhealthy'] else ''} |")
        if nom["outcome"] == "error":
            lines.append(f"| {c.id} | | | | error: {nom.get('error', '')} |")
    reasons = {}
    for k in st.studies:
        for r in [st.nominal] + st.results:
            for ctrl, s in r[k].get("runs", {}).items():
                for reason in s["health"]["reasons"] + [f"marginal {m}" for m in s["health"].get("marginal", [])]:
                    reasons.setdefault((k, ctrl), {}).setdefault(reason.split(":")[0], reason)
    if reasons:
        lines += ["", "An example of each failed check (and of each marginal one):", ""]
        for (k, ctrl), by_check in reasons.items():
            for reason in by_check.values():
                lines.append(f"- {k} {ctrl}: {reason}")
    errors = [(i, k, r[k]["error"]) for i, r in enumerate(st.results) for k in st.studies if "error" in r[k]]
    if errors:
        lines += ["", f"## Runs that raised ({len(errors)})", ""]
        lines += [f"- configuration {i + 1}, {k}: {e}" for i, k, e in errors[:20]]
    lines += ["", "## Unknowns", "", "| unknown | unit | range | why |", "|---|---|---|---|"]
    lines += [f"| {u.name} | {u.unit} | {u.range_text}{' (shift)' if u.mode == 'offset' else ''} | {u.why} |"
              for u in st.unknowns]
    return "\n".join(lines) + "\n"


def plot_margins(st: ClaimsStudy, summ: dict, path: Path, batch=None) -> Path:
    """One histogram per claim: its margin where counted (holds right of 0, fails left)."""
    plt = pyplot()
    ids = list(summ["claims"])
    cols = 3
    rows = max(1, math.ceil(len(ids) / cols))
    fig, axes = plt.subplots(rows, cols, figsize=(4.2 * cols, 2.8 * rows), squeeze=False)
    for ax, cid in zip(axes.flat, ids):
        c = summ["claims"][cid]
        counted = [e for e in c["per_configuration"] if e["outcome"] in COUNTED
                   and e["margin"] is not None and math.isfinite(e["margin"])]
        margins = [e["margin"] for e in counted]
        k = c["counts"]
        if margins:
            bins = np.histogram_bin_edges(margins, bins=min(30, max(5, len(margins) // 4)))
            ax.hist([[e["margin"] for e in counted if e["outcome"] == o] for o in COUNTED], bins=bins, stacked=True,
                    color=["seagreen", "goldenrod", "indianred"], label=list(COUNTED))
        ax.axvline(0.0, color="crimson", lw=1)
        ax.set_title(f"{cid}: holds {k['holds']}, ties {k['ties']}, fails {k['fails']}/{c['n']}, "
                     f"not counted {k['unhealthy'] + k['marginal']}", fontsize=8)
        ax.set_xlabel(f"margin [{c['unit']}]", fontsize=8)
        ax.set_ylabel("configurations", fontsize=8)
        ax.tick_params(labelsize=7)
        if not margins:
            ax.text(0.5, 0.5, "no configuration counted", ha="center", va="center", transform=ax.transAxes,
                    fontsize=8)
    for ax in list(axes.flat)[len(ids):]:
        ax.set_visible(False)
    fig.suptitle(f"Claim margins over {st.samples} configurations (counted where all compared runs are healthy)",
                 fontsize=10)
    fig.tight_layout(rect=(0, 0, 1, 0.97))          # the title above the first row, not over it
    out = save_figure(fig, path, batch=batch)
    plt.close(fig)
    return out


def write_report(st: ClaimsStudy, out_dir: Path) -> list:
    """claims.md, claims.png and claims.json (strict) in out_dir, together or not at all (one
    cosim.results.Batch); returns the paths."""
    summ = summary(st)
    md = report_markdown(st, summ)
    doc = {
        "samples": st.samples, "seed": st.seed, "wall_time_s": st.wall_time, "workers": st.workers, "gains": st.gains,
        "unknowns": [dataclasses.asdict(u) for u in st.unknowns],
        "studies": {k: dataclasses.asdict(s) for k, s in st.studies.items()},
        "health_criteria": dataclasses.asdict(HealthCriteria()),
        "claims": summ["claims"], "health": summ["health"],
        "paper": st.paper,                    # printed beside ours in claims.md
        "configurations": [{"unknowns": c, "studies": r} for c, r in zip(st.configs, st.results)],
        "nominal": st.nominal, "versions": versions(),
    }
    with Batch() as batch:
        return [atomic_write(out_dir / "claims.md", lambda f: f.write(md.encode()), batch),
                plot_margins(st, summ, out_dir / "claims.png", batch),
                write_json(out_dir / "claims.json", doc, batch)]
