"""Evaluation: the paper's metrics on our test splits, as its comparison table.

- :mod:`icon.eval.evaluate`: the protocol, the test frames, one producer per table row,
  :func:`icon.eval.evaluate.evaluate` and the workflow's ``run_evaluation``.
- :mod:`icon.eval.table`: the :class:`Table` and its Markdown / CSV writers.

(``evaluate`` is not re-exported here: it would hide the module of the same name.)
"""

from icon.eval.table import Table, TableRow, write_table

__all__ = ["Table", "TableRow", "write_table"]
