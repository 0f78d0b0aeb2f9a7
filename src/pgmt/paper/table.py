"""The main results table (markdown and LaTeX) from result files and the manifest.

Rows and groups follow the manifest. A row's numbers come from its result file (trained rows)
or from the manifest's quoted values (quoted rows, marked and footnoted with their source);
a trained row without a result file is shown as missing ("—" / "--"), never as zeros. Under a
trained row with ``paper`` numbers, a "(paper)" row quotes what the paper publishes for it
(`PAPER_MARK`, footnoted with the manifest's ``paper_source``), so the gap shows.
Bold marks the best value of a column among the rows evaluated by this project (quoted
numbers come from other protocols and are not ranked); ties at the shown precision are all
bold. Training-cost columns are not ranked.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

from pgmt.eval.results import ResultFileError, quoted_result, table_values
from pgmt.paper.manifest import Manifest


@dataclass(frozen=True)
class Column:
    key: str  # pgmt.eval.results.VALUE_KEYS
    markdown: str
    latex: str
    better: str | None  # "max", "min" or None (not ranked)
    decimals: int | None  # None: integer with thousands separator


COLUMNS = (
    Column(
        "completion_pct", "Completion (%) ↑", r"\shortstack{Completion\\(\%) $\uparrow$}", "max", 2
    ),
    Column("l9_pct", "L9 (%) ↑", r"\shortstack{L9\\(\%) $\uparrow$}", "max", 2),
    Column(
        "body_pos_err_m", "Body Pos. (m) ↓", r"\shortstack{Body Pos.\\(m) $\downarrow$}", "min", 4
    ),
    Column(
        "body_ori_err_deg",
        "Body Ori. (°) ↓",
        r"\shortstack{Body Ori.\\($^\circ$) $\downarrow$}",
        "min",
        2,
    ),
    Column(
        "joint_rmse_rad",
        "Joint RMSE (rad) ↓",
        r"\shortstack{Joint RMSE\\(rad) $\downarrow$}",
        "min",
        4,
    ),
    Column("contact_f1", "Contact F1 ↑", r"\shortstack{Contact\\F1 $\uparrow$}", "max", 4),
    Column("s_per_iteration", "Time (s/iter.)", r"\shortstack{Time\\(s/iter.)}", None, 2),
    Column("peak_gpu_mem_gib", "Max VRAM (GiB)", r"\shortstack{Max VRAM\\(GiB)}", None, 2),
    Column("envs_per_gpu", "Envs/GPU", r"\shortstack{Envs/\\GPU}", None, None),
)
NUM_EVAL_COLUMNS = 6
MISSING_MD = "—"
MISSING_TEX = "--"
PAPER_MARK = "‡"
"""the mark of the rows that quote the paper's numbers for a trained row"""


@dataclass(frozen=True)
class TableRow:
    name: str
    display: str
    group: str
    status: str  # "evaluated", "quoted", "missing" or "paper" (a trained row's published numbers)
    values: dict  # VALUE_KEYS -> float | None
    cite: str | None = None
    mark: str | None = None
    source: str | None = None
    protocol: dict | None = None


def table_rows(manifest: Manifest, results: Mapping[str, dict]) -> list[TableRow]:
    """The table's rows in manifest order (rows with ``in_table: false`` left out)."""
    rows = []
    for r in manifest.rows:
        result = results.get(r.name)
        if r.kind == "quoted":
            if result is not None and result["kind"] != "quoted":
                raise ResultFileError(
                    f"row {r.name!r} is quoted in the manifest but has an evaluated result; "
                    "change its kind to trained in the manifest"
                )
            result = manifest.quoted_results()[r.name]
        elif result is not None and result["kind"] == "quoted":
            raise ResultFileError(
                f"row {r.name!r} is trained by this project: quoted numbers are not allowed for it"
            )
        if not r.in_table:
            continue
        if result is None:
            status, values, protocol = "missing", {c.key: None for c in COLUMNS}, None
        else:
            status = "quoted" if result["kind"] == "quoted" else "evaluated"
            values, protocol = table_values(result), result.get("protocol")
        rows.append(
            TableRow(r.name, r.display, r.group, status, values, r.cite, r.mark, r.source, protocol)
        )
        if r.paper is not None:
            published = table_values(quoted_result(r.name, manifest.paper_source, r.paper))
            rows.append(TableRow(f"{r.name}@paper", f"{r.display} (paper)", r.group, "paper",
                                 published, mark=PAPER_MARK,
                                 source=manifest.paper_source))  # fmt: skip
    return rows


def _fmt(value: float | None, col: Column, latex: bool) -> str | None:
    if value is None:
        return None
    if col.decimals is None:
        text = f"{int(round(value)):,}"
        return text.replace(",", "{,}") if latex else text
    return f"{value:.{col.decimals}f}"


def best_cells(rows: list[TableRow]) -> set[tuple[str, str]]:
    """``(row name, column key)`` pairs to bold (see the module docstring)."""
    out = set()
    for col in COLUMNS:
        if col.better is None:
            continue
        shown = {
            r.name: _fmt(r.values[col.key], col, False) for r in rows if r.status == "evaluated"
        }
        shown = {k: v for k, v in shown.items() if v is not None}
        if not shown:
            continue
        pick = max if col.better == "max" else min
        best = pick(float(v) for v in shown.values())
        out |= {(name, col.key) for name, v in shown.items() if float(v) == best}
    return out


def _protocol_note(rows: list[TableRow]) -> list[str]:
    protos = {r.name: r.protocol for r in rows if r.status == "evaluated"}
    if not protos:
        return []
    keys = ("seed", "episodes_per_cell", "families", "levels", "horizon_s")
    distinct = {tuple(str(p[k]) for k in keys) for p in protos.values()}
    p = next(iter(protos.values()))
    l9 = p["num_episodes"] // len(p["levels"]) if 9 in p["levels"] else 0
    if len(distinct) == 1:
        return [
            f"Evaluated rows: {p['num_episodes']:,} matched episodes of {p['horizon_s']:g} s each "
            f"({len(p['families'])} families × {len(p['levels'])} levels × {p['episodes_per_cell']}, "
            f"protocol seed {p['seed']}); L9 over {l9:,} episodes."
        ]
    listing = ", ".join(
        f"{n}: seed {q['seed']}, {q['episodes_per_cell']}/cell" for n, q in protos.items()
    )
    return [f"WARNING: evaluated rows used different protocols ({listing}); they are not matched."]


def render_markdown(manifest: Manifest, rows: list[TableRow]) -> str:
    """GitHub markdown of the main table with group header rows and footnotes."""
    bold = best_cells(rows)
    lines = [
        "| Policy | " + " | ".join(c.markdown for c in COLUMNS) + " |",
        "|---|" + "|".join("---:" for _ in COLUMNS) + "|",
    ]
    for group, title in manifest.groups:
        members = [r for r in rows if r.group == group]
        if not members:
            continue
        if title:
            lines.append(f"| *{title}* |" + " |" * len(COLUMNS))
        for r in members:
            name = md_escape(r.display)
            if r.status in ("quoted", "paper"):
                name += f" {md_escape(r.mark or '')} (quoted)".replace("  ", " ")
            elif r.status == "missing":
                name += " (missing)"
            cells = _cells(r, bold, latex=False)
            lines.append(f"| {name} | " + " | ".join(cells) + " |")
    notes = ["", *_protocol_note(rows)]
    notes.append(
        "Bold: best among rows evaluated by this project. "
        f"{MISSING_MD}: not available (not reported, or the row has no result file yet)."
    )
    notes += [md_escape(n) for n in _cost_note(rows)]
    for r in rows:
        if r.status == "quoted":
            notes.append(
                md_escape(
                    f"{r.mark or ''} {r.display}: quoted, not evaluated here. Source: {r.source}".strip()
                )
            )
    if any(r.status == "paper" for r in rows):
        notes.append(md_escape(_paper_note(rows)))
    missing = [md_escape(r.display) for r in rows if r.status == "missing"]
    if missing:
        notes.append("Missing (no result file): " + ", ".join(missing) + ".")
    return "\n".join(lines + [n if n == "" else f"- {n}" for n in notes]).rstrip() + "\n"


def _cost_note(rows: list[TableRow]) -> list[str]:
    if not any(r.status == "evaluated" for r in rows):
        return []
    return [
        "Time and Max VRAM of evaluated rows: the mean wall-clock s per PPO iteration of the "
        "evaluated stage on one card at the Envs/GPU shown, and torch's allocated peak on it. "
        "The card holds more (torch's cache, mujoco-warp's buffers, the CUDA context): "
        "training_cost.card_mem_gib in the row's result, where its run logged it."
    ]


def _paper_note(rows: list[TableRow]) -> str:
    source = next(r.source for r in rows if r.status == "paper")
    return (f"{PAPER_MARK} (paper): the row above it as the paper publishes it, quoted (its "
            f"protocol and training budget, not ours; not ranked). Source: {source}")  # fmt: skip


def md_escape(text: str) -> str:
    """Escape markdown emphasis and table characters."""
    return "".join("\\" + ch if ch in "*_|`" else ch for ch in text)


_TEX_ESCAPES = {
    "\\": r"\textbackslash{}",
    "&": r"\&",
    "%": r"\%",
    "$": r"\$",
    "#": r"\#",
    "_": r"\_",
    "{": r"\{",
    "}": r"\}",
    "~": r"\textasciitilde{}",
    "^": r"\^{}",
    "×": r"$\times$",
    "—": "--",
    "°": r"$^\circ$",
}
_TEX_MARKS = {"†": r"$^{\dagger}$", "*": r"$^{*}$", "‡": r"$^{\ddagger}$"}


def tex_escape(text: str) -> str:
    return "".join(_TEX_ESCAPES.get(ch, ch) for ch in text)


def render_latex(manifest: Manifest, rows: list[TableRow]) -> str:
    """A ``tabular`` (booktabs) of the main table, as the paper lays it out."""
    bold = best_cells(rows)
    ncol = len(COLUMNS) + 1
    out = [
        "% Generated by `python -m pgmt.paper` from result files; do not edit by hand.",
        r"\begin{tabular}{l" + "r" * len(COLUMNS) + "}",
        r"\toprule",
        f"& \\multicolumn{{{NUM_EVAL_COLUMNS}}}{{c}}{{Evaluation}} "
        f"& \\multicolumn{{{len(COLUMNS) - NUM_EVAL_COLUMNS}}}{{c}}{{Observed training cost}} \\\\",
        f"\\cmidrule(lr){{2-{NUM_EVAL_COLUMNS + 1}}}\\cmidrule(lr){{{NUM_EVAL_COLUMNS + 2}-{ncol}}}",
        "Policy & " + " & ".join(c.latex for c in COLUMNS) + r" \\",
    ]
    for group, title in manifest.groups:
        members = [r for r in rows if r.group == group]
        if not members:
            continue
        out.append(r"\midrule")
        if title:
            out.append(f"\\multicolumn{{{ncol}}}{{l}}{{\\emph{{{tex_escape(title)}}}}} \\\\")
        for r in members:
            name = tex_escape(r.display)
            if r.group == "ours" and r.status != "paper":
                name = f"\\textbf{{{name}}}"
            if r.status in ("quoted", "paper") and r.mark:
                name += _TEX_MARKS.get(r.mark, f"$^{{{tex_escape(r.mark)}}}$")
            if r.cite and r.status != "paper":
                name += f"~\\cite{{{r.cite}}}"
            if r.status == "missing":
                name += r" \textit{(missing)}"
            cells = _cells(r, bold, latex=True)
            out.append(f"{name} & " + " & ".join(cells) + r" \\")
    out += [r"\bottomrule", r"\end{tabular}"]
    return "\n".join(out) + "\n"


def render_latex_notes(rows: list[TableRow]) -> str:
    """The table's footnotes as a LaTeX paragraph (protocol, bold rule, quoted sources)."""
    notes = [tex_escape(n) for n in _protocol_note(rows)]
    notes.append("Bold: best among rows evaluated by this project; -- : not available.")
    notes += [tex_escape(n) for n in _cost_note(rows)]
    for r in rows:
        if r.status == "quoted":
            mark = _TEX_MARKS.get(r.mark or "", "")
            notes.append(
                f"{mark}{tex_escape(r.display)}: quoted, not evaluated here. Source: {tex_escape(r.source or '')}"
            )
    if any(r.status == "paper" for r in rows):
        note = _paper_note(rows).removeprefix(PAPER_MARK)
        notes.append(_TEX_MARKS[PAPER_MARK] + tex_escape(note))
    missing = [tex_escape(r.display) for r in rows if r.status == "missing"]
    if missing:
        notes.append("Missing (no result file): " + ", ".join(missing) + ".")
    return (
        "% Generated by `python -m pgmt.paper`.\n{\\footnotesize\n" + "\\\\\n".join(notes) + "\n}\n"
    )


def render_breakdowns_markdown(manifest: Manifest, results: Mapping[str, dict]) -> str:
    """Completion (%) with Wilson 95 % intervals by family, level and motion group, one
    table per breakdown, one row per evaluated manifest row (missing rows listed)."""
    evaluated = [
        (r, results[r.name])
        for r in manifest.rows
        if r.name in results and results[r.name]["kind"] == "evaluated"
    ]
    out = [
        "# Completion breakdowns",
        "",
        "Completion % [Wilson 95% interval] (episodes); generated by `python -m pgmt.paper`.",
        "",
    ]
    missing = [
        md_escape(r.display) for r in manifest.rows if r.kind == "trained" and r.name not in results
    ]
    if missing:
        out += ["Missing (no result file): " + ", ".join(missing) + ".", ""]
    for key, title in (
        ("by_family", "family"),
        ("by_level", "level"),
        ("by_motion_group", "motion group"),
    ):
        cats: list[str] = []
        for _, res in evaluated:
            cats += [c for c in res["aggregates"][key] if c not in cats]
        if not cats:
            continue
        head = [f"L{c}" if key == "by_level" else c for c in cats]
        out += [
            f"## By {title}",
            "",
            "| Policy | " + " | ".join(head) + " |",
            "|---|" + "|".join("---:" for _ in cats) + "|",
        ]
        for row, res in evaluated:
            cells = []
            for c in cats:
                b = res["aggregates"][key].get(c)
                if b is None or b["completion"] is None:
                    cells.append(MISSING_MD)
                else:
                    lo, hi = b["completion_ci95"]
                    cells.append(
                        f"{100 * b['completion']:.1f} [{100 * lo:.1f}, {100 * hi:.1f}] ({b['episodes']})"
                    )
            out.append(f"| {md_escape(row.display)} | " + " | ".join(cells) + " |")
        out.append("")
    return "\n".join(out)


def _cells(r, bold: set, latex: bool) -> list[str]:
    """One row's value cells: formatted, missing marked, the column's best in bold."""
    cells = []
    for c in COLUMNS:
        text = _fmt(r.values[c.key], c, latex)
        if text is None:
            text = MISSING_TEX if latex else MISSING_MD
        elif (r.name, c.key) in bold:
            text = f"\\textbf{{{text}}}" if latex else f"**{text}**"
        cells.append(text)
    return cells
