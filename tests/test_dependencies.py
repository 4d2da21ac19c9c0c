"""Dependencies point down: generic code never imports the case study (``ukdyn.robots``).

Checked two ways: statically, every ``import`` statement (module level or inside a function,
absolute or relative) of the generic modules, resolved to an absolute module name; and at run
time, importing the generic packages in a fresh interpreter loads no ``ukdyn.robots`` module.
"""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest

import ukdyn

SRC = Path(ukdyn.__file__).resolve().parent

# Above the generic code, free to use the case study: the case study itself, the command line,
# the sweep engine's built-in unicycle scenarios, and the former homes of moved names (thin
# re-exports, kept importable for existing users).
MAY_IMPORT_ROBOTS = (
    "robots/",
    "commands/",
    "cli.py",
    "sweep/",
    "control/__init__.py",  # PEP 562 re-exports of the unicycle's laws and study, loaded on first use
    "control/regular.py",  # former home of robots.unicycle_laws
    "control/robustness.py",  # former home of robots.unicycle_robustness
)

# modules the brief names explicitly: they must exist, so that the test cannot pass vacuously
MUST_BE_CHECKED = ("report.py", "plotting.py", "tracking_run.py", "export.py", "simulate.py", "inverse.py",
                   "planning.py", "fast/__init__.py", "control/closed_loop.py", "multibody/__init__.py")


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(SRC.parent).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def _imports(source: str, module: str, *, is_package: bool = False) -> list[tuple[int, str]]:
    """(line, absolute module name) of every import in ``source`` of ``module``, nested ones included."""
    package = module if is_package else module.rpartition(".")[0]
    out = []
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            out += [(node.lineno, a.name) for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                base = base[: len(base) - (node.level - 1)]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            out.append((node.lineno, target))
            out += [(node.lineno, f"{target}.{a.name}") for a in node.names]
    return out


def _file_imports(path: Path) -> list[tuple[int, str]]:
    return _imports(path.read_text(encoding="utf-8"), _module_name(path), is_package=path.name == "__init__.py")


def _generic_files() -> list[Path]:
    files = []
    for p in sorted(SRC.rglob("*.py")):
        rel = p.relative_to(SRC).as_posix()
        if not rel.startswith(MAY_IMPORT_ROBOTS):
            files.append(p)
    return files


def test_the_check_sees_the_generic_modules():
    rel = {p.relative_to(SRC).as_posix() for p in _generic_files()}
    assert set(MUST_BE_CHECKED) <= rel
    assert not any(r.startswith("robots/") for r in rel)


def test_the_import_resolver_resolves_relative_and_nested_imports():
    src = ("from ..robots import unicycle\n"
           "import ukdyn.robots.paper_study as ps\n"
           "def f():\n"
           "    from .ekf import pose_sensor\n"
           "    from . import linear\n")
    names = [n for _, n in _imports(src, "ukdyn.control.a")]
    assert names == ["ukdyn.robots", "ukdyn.robots.unicycle", "ukdyn.robots.paper_study", "ukdyn.control.ekf",
                     "ukdyn.control.ekf.pose_sensor", "ukdyn.control", "ukdyn.control.linear"]
    assert [n for _, n in _imports("from ..robots import x", "ukdyn.control", is_package=True)][0] == "ukdyn.robots"


@pytest.mark.parametrize("path", _generic_files(), ids=lambda p: p.relative_to(SRC).as_posix())
def test_generic_module_does_not_import_the_case_study(path):
    bad = [f"line {line}: {name}" for line, name in _file_imports(path)
           if name == "ukdyn.robots" or name.startswith("ukdyn.robots.")]
    assert not bad, (f"{path.relative_to(SRC)} imports the case study ({'; '.join(bad)}): generic code must not "
                     "depend on ukdyn.robots; pass what it needs in as arguments (the caller in robots/ supplies it)")


def test_importing_the_generic_packages_loads_no_case_study():
    code = ("import sys, ukdyn, ukdyn.report, ukdyn.plotting, ukdyn.export, ukdyn.tracking_run, ukdyn.control, "
            "ukdyn.fast, ukdyn.multibody, ukdyn.systems; "
            "print(sorted(m for m in sys.modules if m == 'ukdyn.robots' or m.startswith('ukdyn.robots.')))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, timeout=120)
    assert out.stdout.strip() == "[]"


def test_only_the_command_line_chooses_a_matplotlib_backend():
    """Library code never calls matplotlib.use / pyplot.switch_backend: the caller (the CLI: Agg) chooses."""
    bad = []
    for p in sorted(SRC.rglob("*.py")):
        rel = p.relative_to(SRC).as_posix()
        if rel.startswith("commands/") or rel == "cli.py":
            continue
        for node in ast.walk(ast.parse(p.read_text(encoding="utf-8"))):
            if (isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute)
                    and node.func.attr in ("use", "switch_backend")
                    and isinstance(node.func.value, ast.Name) and node.func.value.id in ("matplotlib", "mpl", "plt")):
                bad.append(f"{rel}:{node.lineno}")
    assert not bad, f"library modules choose a Matplotlib backend: {bad}"
