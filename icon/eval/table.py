"""The comparison table: rows of Chamfer / P2S / Normals per test split, and its writers.

A :class:`TableRow` either carries figures (means over the frames it was produced on)
or says why it could not be produced (``figures`` empty, ``missing`` the reason); the
writers print such a row as "not produced: <reason>" rather than filling it in.
"""

from __future__ import annotations

import csv
import dataclasses
import io
import math
from pathlib import Path

from icon.io import write_text

#: the table's splits, in column order ("all" = test-fp and test-nfp together)
SPLITS = ("test-fp", "test-nfp", "all")
#: the metrics, in column order: Chamfer and P2S in cm, the normal image error
METRICS = ("chamfer_cm", "p2s_cm", "normal")
METRIC_TITLES = {"chamfer_cm": "Chamfer (cm)", "p2s_cm": "P2S (cm)", "normal": "Normals"}
CSV_FIELDS = ("key", "label", "alignment", "how", "missing",
              *(f"{m}_{s}" for s in SPLITS for m in METRICS),
              *(f"frames_{s}" for s in SPLITS))


@dataclasses.dataclass
class TableRow:
    """One row of the table.

    Attributes:
        key: identifier (``ours_br``, ``global`` ...).
        label: the paper's name for it.
        how: one sentence: how the row was produced.
        alignment: "camera" (the frame's known camera) or how else it was aligned.
        figures: ``{split: {metric: mean}}`` for split in :data:`SPLITS`.
        frames: ``{split: number of frames averaged}``.
        missing: why the row could not be produced (figures then empty), else None.
    """

    key: str
    label: str
    how: str
    alignment: str = "camera"
    figures: dict[str, dict[str, float]] = dataclasses.field(default_factory=dict)
    frames: dict[str, int] = dataclasses.field(default_factory=dict)
    missing: str | None = None

    @property
    def produced(self) -> bool:
        return self.missing is None and bool(self.figures)

    def value(self, split: str, metric: str) -> float | None:
        return self.figures.get(split, {}).get(metric)


@dataclasses.dataclass
class Table:
    """The evaluation's result: rows in order, and how the whole table was made."""

    rows: list[TableRow]
    command: str = ""
    notes: list[str] = dataclasses.field(default_factory=list)
    minutes: float | None = None

    def row(self, key: str) -> TableRow:
        for r in self.rows:
            if r.key == key:
                return r
        raise KeyError(key)


def _fmt(value: float | None, metric: str) -> str:
    if value is None or not math.isfinite(value):
        return ""
    return f"{value:.4f}" if metric == "normal" else f"{value:.2f}"


def to_markdown(table: Table) -> str:
    """The table in Markdown: a header row per split x metric, then one line per row on
    how it was produced."""
    head = ["method", "aligned"] + [f"{METRIC_TITLES[m]} {s}" for s in SPLITS for m in METRICS]
    lines = ["| " + " | ".join(head) + " |", "|" + " --- |" * len(head)]
    for r in table.rows:
        if r.produced:
            cells = [_fmt(r.value(s, m), m) for s in SPLITS for m in METRICS]
        else:
            cells = ["not produced"] + [""] * (len(SPLITS) * len(METRICS) - 1)
        lines.append("| " + " | ".join([r.label, r.alignment, *cells]) + " |")
    out = ["# Evaluation on the synthetic test splits", ""]
    if table.command:
        out += ["Regenerate with:", "", "```", table.command, "```", ""]
    out += lines + ["", "How each row was produced:", ""]
    for r in table.rows:
        n = ", ".join(f"{s} {r.frames[s]}" for s in SPLITS[:2] if s in r.frames)
        status = f"not produced: {r.missing}" if not r.produced else f"frames: {n}"
        out.append(f"- **{r.label}** (`{r.key}`): {r.how} ({status})")
    if table.notes:
        out += [""] + [f"{note}" for note in table.notes]
    if table.minutes is not None:
        out += ["", f"Evaluation time: {table.minutes:.1f} min."]
    return "\n".join(out) + "\n"


def to_csv(table: Table) -> str:
    """One line per row (:data:`CSV_FIELDS`); unproduced figures are empty cells."""
    buf = io.StringIO()
    writer = csv.DictWriter(buf, CSV_FIELDS, lineterminator="\n")
    writer.writeheader()
    for r in table.rows:
        line = {"key": r.key, "label": r.label, "alignment": r.alignment, "how": r.how,
                "missing": r.missing or ""}
        for s in SPLITS:
            line[f"frames_{s}"] = r.frames.get(s, "")
            for m in METRICS:
                v = r.value(s, m)
                line[f"{m}_{s}"] = "" if v is None else repr(float(v))
        writer.writerow(line)
    return buf.getvalue()


def from_csv(text: str) -> list[TableRow]:
    """The rows of :func:`to_csv` output (figures exact: written with ``repr``)."""
    rows = []
    for line in csv.DictReader(io.StringIO(text)):
        figures: dict[str, dict[str, float]] = {}
        frames: dict[str, int] = {}
        for s in SPLITS:
            vals = {m: float(line[f"{m}_{s}"]) for m in METRICS if line[f"{m}_{s}"] != ""}
            if vals:
                figures[s] = vals
            if line[f"frames_{s}"] != "":
                frames[s] = int(line[f"frames_{s}"])
        rows.append(TableRow(key=line["key"], label=line["label"], how=line["how"],
                             alignment=line["alignment"], figures=figures, frames=frames,
                             missing=line["missing"] or None))
    return rows


def write_table(table: Table, md_path: str | Path, csv_path: str | Path) -> None:
    """Write ``benchmark.md`` and ``benchmark.csv`` (each atomically)."""
    write_text(md_path, to_markdown(table))
    write_text(csv_path, to_csv(table))
