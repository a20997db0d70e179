"""Size of the filter package: lines per file and per function (issue 17 item 5: no file over 800 lines, no
function over 120).

    PYTHONPATH=$PWD .venv/bin/python bench/check_filter_size.py [--package filter] [--max-file 800] [--max-func 120]

Prints every file with its line count and longest function, then the files and functions over the limits; exits
1 when there are any.
"""

from __future__ import annotations

import argparse
import ast
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def functions(tree: ast.AST) -> list[tuple[str, int]]:
    """(qualified name, lines) of every function and method in a module, nested ones included."""
    out: list[tuple[str, int]] = []

    def walk(node: ast.AST, prefix: str) -> None:
        for child in ast.iter_child_nodes(node):
            if isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef)):
                name = f"{prefix}{child.name}"
                start = min([child.lineno, *(d.lineno for d in child.decorator_list)])
                out.append((name, int(child.end_lineno or child.lineno) - start + 1))
                walk(child, name + ".")
            elif isinstance(child, ast.ClassDef):
                walk(child, f"{prefix}{child.name}.")

    walk(tree, "")
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--package", default="filter")
    ap.add_argument("--max-file", type=int, default=800)
    ap.add_argument("--max-func", type=int, default=120)
    a = ap.parse_args()
    over: list[str] = []
    print("| file | lines | longest function (lines) |")
    print("|---|---|---|")
    for path in sorted((ROOT / a.package).glob("*.py")):
        text = path.read_text(encoding="utf-8")
        n = len(text.splitlines())
        funcs = functions(ast.parse(text))
        name, longest = max(funcs, key=lambda f: f[1]) if funcs else ("-", 0)
        print(f"| {path.relative_to(ROOT)} | {n} | {name} ({longest}) |")
        if n > a.max_file:
            over.append(f"{path.relative_to(ROOT)}: {n} lines > {a.max_file}")
        over += [f"{path.relative_to(ROOT)}::{f}: {k} lines > {a.max_func}" for f, k in funcs if k > a.max_func]
    print()
    print("\n".join(over) if over else f"every file <= {a.max_file} lines, every function <= {a.max_func}")
    return 1 if over else 0


if __name__ == "__main__":
    sys.exit(main())
