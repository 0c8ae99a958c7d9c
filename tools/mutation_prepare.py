"""Prepare tools/mutation.sh's scratch copy for mutating one module with mutmut.

    python3 tools/mutation_prepare.py WORKDIR MODULE TEST...

- pyproject.toml's [tool.mutmut] gets `only_mutate = [MODULE]`, the tests to select, and
  tools/mutmut_fixtures.py as a pytest plugin;
- MODULE's decorated functions (`@register`, `@torch.no_grad()`) become undecorated ones followed by
  `name = decorator(name)`, which Python defines as the same thing: mutmut skips decorated functions,
  and the term functions are all decorated. @property, @staticmethod and @classmethod stay.
"""

from __future__ import annotations

import ast
import re
import sys
from pathlib import Path

KEEP = {"property", "staticmethod", "classmethod"}


def undecorate(source: str) -> str:
    lines = source.splitlines(keepends=True)
    edits = []  # (first decorator line, def line, last line of the body, indent, name, decorators)
    for node in ast.walk(ast.parse(source)):
        if not isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef) or not node.decorator_list:
            continue
        names = [ast.unparse(d) for d in node.decorator_list]
        if any(name in KEEP or name.endswith((".setter", ".getter", ".deleter")) for name in names):
            continue
        first = min(d.lineno for d in node.decorator_list)
        indent = lines[node.lineno - 1][: node.col_offset]
        edits.append((first, node.lineno, node.end_lineno, indent, node.name, names))
    for first, def_line, end, indent, name, names in sorted(edits, reverse=True):
        applied = name
        for decorator in reversed(names):  # the innermost decorator applies first
            applied = f"{decorator}({applied})"
        lines.insert(end, f"{indent}{name} = {applied}\n")
        del lines[first - 1 : def_line - 1]
    return "".join(lines)


def toml_list(items: list[str]) -> str:
    return "[" + ", ".join(f'"{item}"' for item in items) + "]"


def replace_once(text: str, pattern: str, replacement: str) -> str:
    """`text` with the one match of `pattern` (a multi-line regex) replaced; exits if there is not one."""
    text, count = re.subn(pattern, replacement, text, flags=re.MULTILINE | re.DOTALL)
    if count != 1:
        sys.exit(f"mutation_prepare.py: {count} matches of {pattern!r} in pyproject.toml, not 1")
    return text


def main(workdir: Path, module: str, tests: list[str]) -> None:
    pyproject = workdir / "pyproject.toml"
    text = pyproject.read_text()
    text = replace_once(text, r"^only_mutate = \[.*?^\]$", f"only_mutate = {toml_list([module])}")
    text = replace_once(
        text,
        r"^pytest_add_cli_args_test_selection = [^\n]*$",
        f"pytest_add_cli_args_test_selection = {toml_list(tests)}",
    )
    # every test is credited with its shared fixtures' calls (tools/mutmut_fixtures.py)
    text = replace_once(
        text, r"^pytest_add_cli_args = \[", 'pytest_add_cli_args = ["-p", "tools.mutmut_fixtures", '
    )
    pyproject.write_text(text)
    source = workdir / module
    source.write_text(undecorate(source.read_text()))


if __name__ == "__main__":
    main(Path(sys.argv[1]), sys.argv[2], sys.argv[3:])
