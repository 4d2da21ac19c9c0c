"""``ukdyn closed-forms``: print the closed forms the library derives for the unicycle."""

from __future__ import annotations

import argparse


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--latex", action="store_true", help="print LaTeX instead of plain text")


def run(args: argparse.Namespace) -> int:
    import sympy as sp

    from ..robots import unicycle_tracking

    forms = unicycle_tracking().closed_forms()
    for label, expr in forms.items():
        print(f"{label}:")
        print(sp.latex(expr) if args.latex else sp.pretty(expr, use_unicode=True))
        print()
    return 0
