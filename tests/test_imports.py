"""Imports sit at the top of a module; one inside a function says why.

An ``import`` inside a function or method of ``icon/`` needs a comment giving its reason
(``# lazy: mediapipe takes 0.8 s to import; ...``): on the import's own line(s), or on a
line of its own directly above it or above an earlier import of the same run of imports.
A comment that is only a linter directive (``# noqa``, ``# type: ignore``) is no reason.
Checked with ``ast`` and ``tokenize``; nothing is imported.
"""

from __future__ import annotations

import ast
import io
import re
import tokenize
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent / "icon"
#: files whose in-function imports are still to be explained: other changes were editing
#: them when this test came in (the test below fails once a file here is done: drop it)
NOT_YET: frozenset[str] = frozenset()  # none today
_DIRECTIVE = re.compile(r"^(noqa\b.*|type:.*|pragma:.*|fmt:.*|isort:.*)$")


def _comments(source: str) -> tuple[dict[int, str], set[int]]:
    """line -> comment text (directives removed), and the lines that are only a comment."""
    text: dict[int, str] = {}
    alone: set[int] = set()
    previous_end = 0
    for token in tokenize.generate_tokens(io.StringIO(source).readline):
        if token.type == tokenize.COMMENT:
            body = token.string.lstrip("#").strip()
            if body and not _DIRECTIVE.match(body):
                text[token.start[0]] = body
                if previous_end < token.start[0]:
                    alone.add(token.start[0])
        elif token.type not in (tokenize.NL, tokenize.NEWLINE, tokenize.INDENT,
                                tokenize.DEDENT):
            previous_end = token.end[0]
    return text, alone


def _statement_lists(node: ast.AST):
    for field in ("body", "orelse", "finalbody"):
        block = getattr(node, field, None)
        if isinstance(block, list) and block and isinstance(block[0], ast.stmt):
            yield block
    for handler in getattr(node, "handlers", []):
        yield handler.body
    for case in getattr(node, "cases", []):
        yield case.body


def unexplained_imports(source: str, filename: str = "<source>") -> list[str]:
    """``"line: import ..."`` for every import inside a function of ``source`` without a
    comment giving its reason (see the module docstring)."""
    text, alone = _comments(source)

    found = []

    def walk(node: ast.AST, in_function: bool) -> None:
        for block in _statement_lists(node):
            covered = False  # by a comment line above this import or an earlier one of the run
            for stmt in block:
                if isinstance(stmt, (ast.Import, ast.ImportFrom)):
                    covered = covered or (stmt.lineno - 1) in alone
                    own = any(line in text for line in range(stmt.lineno, stmt.end_lineno + 1))
                    if in_function and not (own or covered):
                        found.append(f"{stmt.lineno}: {ast.unparse(stmt)}")
                else:
                    covered = False
                walk(stmt, in_function or isinstance(stmt, (ast.FunctionDef,
                                                             ast.AsyncFunctionDef)))

    walk(ast.parse(source, filename), False)
    return found


SAMPLE = '''
import os  # the top: no reason needed


def plain():
    import json
    return json


def inline():
    import json  # lazy: a reason
    return json


def above():
    # lazy: a reason for the run below
    import json

    import csv
    from os import path
    return json, csv, path


def within_a_run():
    import json  # lazy: a reason of its own
    # lazy: another reason
    import csv
    import io
    return json, csv, io


def directive_only():
    import json  # noqa: F401


def too_far():
    # a comment with a blank line after it explains nothing

    import json


class Holder:
    def method(self):
        if True:
            def nested():
                import json
                import csv  # lazy: a reason of its own
'''


def test_the_check_finds_an_import_without_a_reason() -> None:
    assert unexplained_imports(SAMPLE) == [
        "6: import json", "33: import json", "39: import json", "46: import json"]


def _relative(path: Path) -> str:
    return path.relative_to(ROOT).as_posix()


def test_imports_inside_functions_say_why() -> None:
    paths = sorted(ROOT.rglob("*.py"))
    assert len(paths) > 50  # the walk saw the package
    missing = [f"icon/{_relative(p)}:{hit}" for p in paths if _relative(p) not in NOT_YET
               for hit in unexplained_imports(p.read_text(), str(p))]
    assert not missing, (
        "imports inside functions without a reason: move each to the top of its module, "
        "or say on its line (or the line above) why it cannot be there\n    "
        + "\n    ".join(missing))


def test_the_files_not_yet_done_still_need_it() -> None:
    done = [name for name in sorted(NOT_YET)
            if not unexplained_imports((ROOT / name).read_text())]
    assert not done, f"drop these from NOT_YET, their imports all say why now: {done}"
