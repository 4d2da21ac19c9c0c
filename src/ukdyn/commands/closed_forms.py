"""``ukdyn closed-forms``: print the closed forms the library derives for the unicycle."""

from __future__ import annotations

import argparse

from ._common import add_progress_option, phase


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--latex", action="store_true", help="print LaTeX instead of plain text")
    add_progress_option(p)


def run(args: argparse.Namespace) -> int:
    import sympy as sp

    from ..robots import unicycle_tracking

    phase(
        "ukdyn closed-forms", "deriving the tracking law (Eqs. 51-87) symbolically (about 10 s) ...", enabled=not args.no_progress
    )
    forms = unicycle_tracking().closed_forms()
    phase("ukdyn closed-forms", f"printing {len(forms)} closed forms ...", enabled=not args.no_progress)
    for label, expr in forms.items():
        print(f"{label}:")
        print(sp.latex(expr) if args.latex else sp.pretty(expr, use_unicode=True))
        print()
    return 0
