"""Size limits of a package: no file over ``--max-file`` lines (default 800), no function over ``--max-func``
lines (default 120, decorators and docstring included). Prints the largest of each and every violation; exit
status 1 on a violation.

    .venv/bin/python bench/check_sizes.py [smoother] [--max-file 800] [--max-func 120]
"""

from __future__ import annotations

import argparse
import ast
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def function_lengths(path: Path) -> list[tuple[str, int]]:
    """(qualified name, lines) of every function and method in ``path``."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    out: list[tuple[str, int]] = []

    def visit(node: ast.AST, prefix: str) -> None:
        for child in ast.iter_child_nodes(node):
            if isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef)):
                start = min([child.lineno, *(d.lineno for d in child.decorator_list)])
                out.append((f"{prefix}{child.name}", (child.end_lineno or child.lineno) - start + 1))
                visit(child, f"{prefix}{child.name}.")
            elif isinstance(child, ast.ClassDef):
                visit(child, f"{prefix}{child.name}.")

    visit(tree, "")
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("packages", nargs="*", default=["smoother"])
    ap.add_argument("--max-file", type=int, default=800)
    ap.add_argument("--max-func", type=int, default=120)
    a = ap.parse_args()
    bad = 0
    for pkg in a.packages:
        files = sorted((REPO / pkg).rglob("*.py"))
        sizes = [(p, len(p.read_text(encoding="utf-8").splitlines())) for p in files]
        funcs = [(p, name, n) for p in files for name, n in function_lengths(p)]
        big_file = max(sizes, key=lambda x: x[1])
        big_func = max(funcs, key=lambda x: x[2])
        print(f"{pkg}: {len(files)} files, {len(funcs)} functions; largest file "
              f"{big_file[0].relative_to(REPO)} ({big_file[1]} lines), largest function "
              f"{big_func[0].relative_to(REPO)}::{big_func[1]} ({big_func[2]} lines)")
        for p, n in sizes:
            if n > a.max_file:
                bad += 1
                print(f"  file over {a.max_file} lines: {p.relative_to(REPO)} ({n})")
        for p, name, n in funcs:
            if n > a.max_func:
                bad += 1
                print(f"  function over {a.max_func} lines: {p.relative_to(REPO)}::{name} ({n})")
    print("ok" if not bad else f"{bad} over the limits")
    sys.exit(1 if bad else 0)


if __name__ == "__main__":
    main()
