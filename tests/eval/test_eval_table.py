"""The evaluation table and its Markdown / CSV writers."""

from __future__ import annotations

from icon.eval.table import (
    METRICS,
    SPLITS,
    Table,
    TableRow,
    from_csv,
    to_csv,
    to_markdown,
    write_table,
)


def _table() -> Table:
    figures = {s: {m: 1.0 + 0.1 * i + 0.01 * j for j, m in enumerate(METRICS)}
               for i, s in enumerate(SPLITS)}
    done = TableRow("ours", "Ours", "made by hand", figures=figures,
                    frames={"test-fp": 2, "test-nfp": 2, "all": 4})
    fit = TableRow("fit", "Body only (our fit)", "a fit", alignment="image + similarity ICP",
                   figures={"test-fp": {"chamfer_cm": 1 / 3, "p2s_cm": 0.5, "normal": 0.125}},
                   frames={"test-fp": 1, "test-nfp": 0, "all": 1})
    todo = TableRow("global", "Global", "not trained", missing="no checkpoint")
    return Table([done, fit, todo], command="snakemake evaluate", notes=["a note"], minutes=1.5)


def test_csv_round_trip_is_exact():
    table = _table()
    rows = from_csv(to_csv(table))
    assert [r.key for r in rows] == ["ours", "fit", "global"]
    for got, want in zip(rows, table.rows, strict=True):
        assert (got.label, got.how, got.alignment, got.missing) == \
            (want.label, want.how, want.alignment, want.missing)
        assert got.figures == want.figures and got.frames == want.frames
    assert rows[1].value("test-fp", "chamfer_cm") == 1 / 3  # repr: exact
    assert rows[1].value("test-nfp", "chamfer_cm") is None


def test_markdown_has_every_row_its_provenance_and_the_command():
    md = to_markdown(_table())
    lines = md.splitlines()
    header = next(line for line in lines if line.startswith("| method"))
    assert header.count("|") == 2 + len(SPLITS) * len(METRICS) + 1
    ours = next(line for line in lines if line.startswith("| Ours |"))
    assert "| 1.00 | 1.01 | 0.0200 |" not in ours and "| 1.00 | 1.01 | 1.0200 |" in ours
    glob = next(line for line in lines if line.startswith("| Global |"))
    assert "not produced" in glob and "1." not in glob
    assert "- **Global** (`global`): not trained (not produced: no checkpoint)" in md
    assert "- **Ours** (`ours`): made by hand (frames: test-fp 2, test-nfp 2)" in md
    assert "snakemake evaluate" in md and "a note" in md and "1.5 min" in md


def test_written_atomically_and_read_back(tmp_path):
    write_table(_table(), tmp_path / "b.md", tmp_path / "b.csv")
    assert (tmp_path / "b.md").read_text() == to_markdown(_table())
    assert [r.key for r in from_csv((tmp_path / "b.csv").read_text())] == ["ours", "fit", "global"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["b.csv", "b.md"]
