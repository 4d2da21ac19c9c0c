"""The generated closed loop printed as C, for the ahead-of-time single rollout.

``c_source`` prints the functions of the generated Python text (``prepare``, ``timeblock``,
``_rhs``, ``outputs``, ``posres``; read from its syntax tree) and the RK rollout ``_run`` (from the
layout, as :mod:`.rk` prints it in Python) as C, operation for operation: every operation is the
IEEE operation of the Python text, integer powers by numba's square-and-multiply, the Jacobi
pseudoinverse of :mod:`ukdyn.fast.jacobi`.  Building, caching and loading the library is
:mod:`ukdyn.fast.cbackend`.
"""

from __future__ import annotations

import ast
import math
from pathlib import Path
from typing import Sequence

from ...integrators import ButcherTableau
from ..codegen import BLOWUP, DRIFT_TOL
from ..layout import Layout
from ..spec import ClosedLoopSpec
from .rk import qnorm, rk_constants, stage_sum

__all__ = ["c_source", "INLINE_MAX_LINES"]

INLINE_MAX_LINES = 400
"""Largest ``_rhs`` (C statements) inlined into the RK stages; larger ones are called."""

_MATH = {
    "sqrt": "sqrt",
    "sin": "sin",
    "cos": "cos",
    "tan": "tan",
    "exp": "exp",
    "log": "log",
    "atan2": "atan2",
    "floor": "floor",
    "asin": "asin",
    "acos": "acos",
    "atan": "atan",
    "sinh": "sinh",
    "cosh": "cosh",
    "tanh": "tanh",
    "fabs": "fabs",
    "isfinite": "isfinite",
    "pow": "pow",
    "ceil": "ceil",
    "log10": "log10",
}
_MATH_CONST = {"pi": repr(math.pi), "e": repr(math.e), "tau": repr(math.tau), "inf": "INFINITY", "nan": "NAN"}
_BIN = {ast.Add: "+", ast.Sub: "-", ast.Mult: "*", ast.Div: "/"}
_CMP = {ast.Gt: ">", ast.GtE: ">=", ast.Lt: "<", ast.LtE: "<=", ast.Eq: "==", ast.NotEq: "!="}


class _Unsupported(ValueError):
    """A construct of the generated text that the C printer does not know."""


def _expr(node: ast.AST) -> str:
    if isinstance(node, ast.Constant):
        v = node.value
        if isinstance(v, bool):
            return "1.0" if v else "0.0"
        if isinstance(v, (int, float)):
            return repr(float(v))
        raise _Unsupported(f"constant {v!r}")
    if isinstance(node, ast.Name):
        return node.id
    if (
        isinstance(node, ast.Attribute)
        and isinstance(node.value, ast.Name)
        and node.value.id == "math"
        and node.attr in _MATH_CONST
    ):
        return _MATH_CONST[node.attr]
    if isinstance(node, ast.Subscript):
        return f"{_expr(node.value)}[{_index(node.slice)}]"
    if isinstance(node, ast.BinOp):
        if isinstance(node.op, ast.Pow):
            e = node.right
            neg = isinstance(e, ast.UnaryOp) and isinstance(e.op, ast.USub)
            c = e.operand if isinstance(e, ast.UnaryOp) and neg else e
            if isinstance(c, ast.Constant) and isinstance(c.value, int) and not isinstance(c.value, bool):
                return _static_power(_expr(node.left), -c.value if neg else c.value)
            return f"pow({_expr(node.left)}, {_expr(node.right)})"
        op = _BIN.get(type(node.op))
        if op is None:
            raise _Unsupported(f"operator {type(node.op).__name__}")
        return f"({_expr(node.left)} {op} {_expr(node.right)})"
    if isinstance(node, ast.UnaryOp):
        if isinstance(node.op, ast.USub):
            return f"(-{_expr(node.operand)})"
        if isinstance(node.op, ast.UAdd):
            return _expr(node.operand)
        if isinstance(node.op, ast.Not):
            return f"(!{_expr(node.operand)})"
    if isinstance(node, ast.BoolOp):
        op = " && " if isinstance(node.op, ast.And) else " || "
        return "(" + op.join(_expr(v) for v in node.values) + ")"
    if isinstance(node, ast.Compare):
        if len(node.ops) != 1:
            raise _Unsupported("chained comparison")
        return f"({_expr(node.left)} {_CMP[type(node.ops[0])]} {_expr(node.comparators[0])})"
    if isinstance(node, ast.IfExp):
        return f"({_expr(node.test)} ? {_expr(node.body)} : {_expr(node.orelse)})"
    if isinstance(node, ast.Call):
        f = node.func
        args = [_expr(a) for a in node.args]
        if isinstance(f, ast.Attribute) and isinstance(f.value, ast.Name) and f.value.id == "math" and f.attr in _MATH:
            return f"{_MATH[f.attr]}({', '.join(args)})"
        if isinstance(f, ast.Name) and f.id == "abs" and len(args) == 1:
            return f"fabs({args[0]})"
        if isinstance(f, ast.Name) and f.id in ("max", "min") and len(args) >= 2:
            return _minmax(f.id, args)
    raise _Unsupported(ast.dump(node)[:120])


def _minmax(kind: str, args: Sequence[str]) -> str:
    # Python's max/min: keep the first extreme (a later value replaces it only if strictly larger)
    out = args[0]
    for a in args[1:]:
        out = f"_ukd_{kind}2({out}, {a})"
    return out


def _static_power(x: str, k: int) -> str:
    """numba's x ** k for a literal integer k: square-and-multiply unrolled, 1/r for k < 0."""
    if abs(k) > 0x10000:
        return f"pow({x}, {float(k)!r})"
    return f"_ukd_ipow({x}, {k})"


def _index(node: ast.AST) -> str:
    if isinstance(node, ast.Constant) and isinstance(node.value, int):
        return str(node.value)
    if isinstance(node, ast.Tuple):
        raise _Unsupported("2-d index")
    return f"(long)({_expr(node)})"


class _Func:
    """One generated function printed as C; ``ret`` says what a ``return`` of the Python text means."""

    def __init__(self, fdef: ast.FunctionDef, ret: str, width: int = 0) -> None:
        self.ret = ret  # "code" (int), "tuple" (into the out pointer), "code_tuple" (code, then values)
        self.width = width
        self.locals: list[str] = []
        self.seen: set[str] = set(a.arg for a in fdef.args.args)
        self.body: list[str] = []
        self.tmp = 0
        for st in fdef.body:
            if isinstance(st, ast.Expr) and isinstance(st.value, ast.Constant):
                continue  # docstring
            self.stmt(st, 1)

    def local(self, name: str) -> None:
        if name not in self.seen:
            self.seen.add(name)
            self.locals.append(name)

    def stmt(self, st: ast.stmt, lvl: int) -> None:
        ind = "    " * lvl
        w = self.body.append
        if isinstance(st, ast.Assign) and len(st.targets) == 1:
            tg = st.targets[0]
            if isinstance(tg, ast.Name):
                self.local(tg.id)
                w(f"{ind}{tg.id} = {_expr(st.value)};")
                return
            if isinstance(tg, ast.Subscript):
                w(f"{ind}{_expr(tg)} = {_expr(st.value)};")
                return
            if (
                isinstance(tg, ast.Tuple)
                and isinstance(st.value, ast.Call)
                and isinstance(st.value.func, ast.Name)
                and st.value.func.id.startswith("_pinv")
            ):
                m = int(st.value.func.id[5:])
                K, v, rtol = st.value.args
                names = [e.id for e in tg.elts]  # type: ignore[attr-defined]
                for nm in names:
                    self.local(nm)
                self.tmp += 1
                k = self.tmp
                flat = [e for row in K.elts for e in (row.elts if isinstance(row, ast.Tuple) else [row])]  # type: ignore[attr-defined]
                w(f"{ind}{{ double K{k}[{m * m}] = {{{', '.join(_expr(e) for e in flat)}}};")
                w(f"{ind}  double v{k}[{m}] = {{{', '.join(_expr(e) for e in v.elts)}}};")  # type: ignore[attr-defined]
                w(f"{ind}  double x{k}[{m}]; _ukd_pinv({m}, K{k}, v{k}, {_expr(rtol)}, x{k});")
                w(ind + "  " + " ".join(f"{nm} = x{k}[{i}];" for i, nm in enumerate(names)) + " }")
                return
        if isinstance(st, ast.AugAssign) and isinstance(st.target, ast.Name) and type(st.op) in _BIN:
            w(f"{ind}{st.target.id} = {st.target.id} {_BIN[type(st.op)]} {_expr(st.value)};")
            return
        if isinstance(st, ast.If):
            w(f"{ind}if ({_expr(st.test)}) {{")
            for s in st.body:
                self.stmt(s, lvl + 1)
            if st.orelse:
                w(f"{ind}}} else {{")
                for s in st.orelse:
                    self.stmt(s, lvl + 1)
            w(f"{ind}}}")
            return
        if isinstance(st, ast.Return):
            rv: ast.expr = st.value if st.value is not None else ast.Constant(0)
            if self.ret == "code":
                w(f"{ind}return (int)({_expr(rv)});")
                return
            elts = list(rv.elts) if isinstance(rv, ast.Tuple) else [rv]
            if self.ret == "code_tuple":
                code, vals = elts[0], elts[1:]
                w(ind + "".join(f"out[{i}] = {_expr(e)}; " for i, e in enumerate(vals)) + f"return (int)({_expr(code)});")
                return
            w(ind + "".join(f"out[{i}] = {_expr(e)}; " for i, e in enumerate(elts)) + "return 0;")
            return
        raise _Unsupported(ast.dump(st)[:120])

    def text(self, head: str) -> str:
        decl = [f"    double {', '.join(self.locals[i : i + 12])};" for i in range(0, len(self.locals), 12)]
        return head + " {\n" + "\n".join(decl + self.body) + "\n    return 0;\n}\n"


def prelude() -> str:
    """The C helpers every library starts with (``prelude.c`` next to this module): numba's integer
    power, Python's max/min, and the Jacobi pseudoinverse of :mod:`ukdyn.fast.jacobi` in C."""
    return "\n" + (Path(__file__).parent / "prelude.c").read_text(encoding="utf-8")


def _functions(py_source: str) -> dict[str, ast.FunctionDef]:
    tree = ast.parse(py_source)
    return {st.name: st for st in tree.body if isinstance(st, ast.FunctionDef)}


def _run_c(layout: Layout, tab: ButcherTableau, nt: int, npp: int) -> str:
    """``ukdyn_rollout``: the text of :func:`ukdyn.fast.printers.rk.run_source` in C, operation for operation."""
    st = tab.stages
    n = layout.n
    nz = layout.nz
    nu = layout.n_inputs
    ny = layout.n_outputs
    nf = layout.n_residuals
    nr = n + nu
    L = [
        "int ukdyn_rollout(const double *z0, const double *p, double *s, double t0, double dt, long nsteps,",
        "                  double *Z, double *U, double *acc, int record, double *zout, long *step) {",
        f"    double pp[{npp}], TA[{nt}], r[{nr + 1}], y[{nz}], zz[{nz}];",
        "    long n;",
        "    int code = prepare(p, pp);",
        "    if (code != 0) { *step = 0; return code; }",
    ]
    w = L.append
    L += [f"    double x{i} = z0[{i}];" for i in range(nz)] + [f"    double acc{i} = acc[{i}];" for i in range(ny)]
    L += [f"    double k{i}_{j};" for i in range(st) for j in range(nz)]
    L += [f"    double u{j} = 0.0;" for j in range(nu)]
    w(f"    double lim2 = {BLOWUP * BLOWUP!r} * _ukd_max2(1.0, {' + '.join(f'x{i} * x{i}' for i in range(nz))});")
    if nf:
        w(f"    double f0[{nf}], fv[{nf}], flim;")
        L += [f"    zz[{i}] = x{i};" for i in range(nz)]
        w("    posres(t0, zz, p, f0);")
        w(f"    flim = {DRIFT_TOL!r} * _ukd_max2(1.0, {qnorm(n, 'x{i}').replace('math.sqrt', 'sqrt')});")
    w("    if (record) {")
    L += [f"        Z[{i}] = x{i};" for i in range(nz)]
    w("    }")
    consts, cs, first = rk_constants(tab)
    L += [f"    double {c.strip()};" for c in consts]
    one = first.get(1.0)
    Ts = [i for c, i in sorted(first.items()) if c != 0.0]
    L += [f"    double T{i}[{nt}], tc{i};" for i in Ts]
    w("    timeblock(t0, p, pp, s, TA);")
    w("    for (n = 0; n < nsteps; n++) {")
    w("        double t = t0 + dt * (double)n;")
    for i in Ts:
        w(f"        tc{i} = t + hc{i};")
        w(f"        timeblock(tc{i}, p, pp, s, T{i});")
    for i in range(st):
        terms = [j for j in range(i) if tab.a[i, j] != 0.0]
        if terms:
            for rr in range(nz):
                w(f"        y[{rr}] = {stage_sum(f'x{rr}', f'ha{i}', [(j, f'k{j}_{rr}') for j in terms])};")
        else:
            L += [f"        y[{rr}] = x{rr};" for rr in range(nz)]
        tname, Tname = ("t", "TA") if cs[i] == 0.0 else (f"tc{first[cs[i]]}", f"T{first[cs[i]]}")
        w(f"        code = rhs_({tname}, {Tname}, y, p, pp, r);")
        w("        if (code != 0) { *step = n; return code; }")
        L += [f"        k{i}_{n + rr} = r[{rr}];" for rr in range(n)]
        L += [f"        u{j} = r[{n + j}];" for j in range(nu)]
        L += [f"        k{i}_{rr} = y[{n + rr}];" for rr in range(n)]
        if i == 0 and nu:
            w("        if (record) {")
            L += [f"            U[n * {nu} + {j}] = u{j};" for j in range(nu)]
            w("        }")
    bs = [i for i in range(st) if tab.b[i] != 0.0]
    L += [f"        x{rr} = {stage_sum(f'x{rr}', 'hb', [(i, f'k{i}_{rr}') for i in bs])};" for rr in range(nz)]
    zs = [f"x{rr}" for rr in range(nz)]
    w(f"        if (!({' + '.join(f'{z} * {z}' for z in zs)} <= lim2)) {{")
    w(f"            if (!isfinite({' + '.join(f'{z} * 0.0' for z in zs)})) {{ *step = n; return 6; }}")
    w("            if (record) {")
    L += [f"                Z[(n + 1) * {nz} + {rr}] = x{rr};" for rr in range(nz)]
    w("            }")
    w("            *step = n + 1; return 7;")
    w("        }")
    if nf:
        L += [f"        zz[{rr}] = x{rr};" for rr in range(nz)]
        w("        posres(t0 + dt * (double)(n + 1), zz, p, fv);")
        dterms = [f"fabs(fv[{k}] - f0[{k}])" for k in range(nf)]
        dr = dterms[0] if nf == 1 else _minmax("max", dterms)
        w(f"        if (!({dr} <= flim)) {{")
        w("            if (record) {")
        L += [f"                Z[(n + 1) * {nz} + {rr}] = x{rr};" for rr in range(nz)]
        w("            }")
        w("            *step = n + 1; return 8;")
        w("        }")
    w("        if (record) {")
    L += [f"            Z[(n + 1) * {nz} + {rr}] = x{rr};" for rr in range(nz)]
    w("        }")
    w("        double tn = t0 + dt * (double)(n + 1);")
    if one is not None:
        w(f"        if (tn == tc{one}) memcpy(TA, T{one}, sizeof(TA));")
        w("        else timeblock(tn, p, pp, s, TA);")
    else:
        w("        timeblock(tn, p, pp, s, TA);")
    if ny:
        w(f"        double o[{ny}];")
        L += [f"        zz[{rr}] = x{rr};" for rr in range(nz)]
        w("        outputs(tn, TA, zz, p, o);")
        L += [f"        acc{j} += o[{j}] * o[{j}];" for j in range(ny)]
    w("    }")
    if nu:
        w("    if (record) {")
        L += [f"        zz[{rr}] = x{rr};" for rr in range(nz)]
        w("        code = rhs_(t0 + dt * (double)nsteps, TA, zz, p, pp, r);")
        w("        if (code != 0) { *step = nsteps; return code; }")
        L += [f"        U[nsteps * {nu} + {j}] = r[{n + j}];" for j in range(nu)]
        w("    }")
    L += [f"    zout[{rr}] = x{rr};" for rr in range(nz)] + [f"    acc[{j}] = acc{j};" for j in range(ny)]
    w("    *step = nsteps;")
    w("    return 0;")
    w("}")
    L += [
        "",
        "/* rollouts b0 .. b1-1 of a batch, each by ukdyn_rollout (the same numbers as one by one) */",
        "int ukdyn_rollout_batch(const double *Z0, const double *P, const double *S0, double t0, double dt,",
        "                        long nsteps, double *Zout, int store_all, double *acc, int64_t *status, int64_t *fail,",
        "                        long b0, long b1) {",
        f"    const int nz = {nz}, npar = {max(layout.n_params, 0)}, ny = {ny}, nu = {max(nu, 1)};",
        "    double *U = NULL;",
        "    long b;",
        "    if (store_all) {",
        "        U = (double *)malloc(sizeof(double) * (size_t)(nsteps + 1) * (size_t)nu);",
        "        if (U == NULL) return -1;",
        "    }",
        "    for (b = b0; b < b1; b++) {",
        "        double s[2], a[ny > 0 ? ny : 1];",
        "        long step = 0, j;",
        "        s[0] = S0[0]; s[1] = S0[1];",
        "        for (j = 0; j < ny; j++) a[j] = 0.0;",
        "        double *Z = store_all ? Zout + (size_t)b * (size_t)(nsteps + 1) * nz : NULL;",
        "        double *zf = store_all ? Z + (size_t)nsteps * nz : Zout + (size_t)b * nz;",
        "        int code = ukdyn_rollout(Z0 + (size_t)b * nz, P + (size_t)b * npar, s, t0, dt, nsteps, Z, U, a,",
        "                                 store_all, zf, &step);",
        "        status[b] = (int64_t)code;",
        "        fail[b] = (int64_t)step;",
        "        for (j = 0; j < ny; j++) acc[(size_t)b * ny + j] = a[j];",
        "    }",
        "    free(U);",
        "    return 0;",
        "}",
    ]
    return "\n".join(L) + "\n"


def c_source(spec: ClosedLoopSpec, py_source: str) -> str:
    """C text of the single rollout of the generated module ``py_source`` (the numba flavour).

    Raises
    ------
    ValueError
        When the generated text uses a construct the C printer does not know (the caller then
        keeps the numba path).
    """
    fs = _functions(py_source)
    ns: dict[str, int] = {}
    for line in py_source.splitlines():
        if line.startswith(("NPP = ", "NT = ")):
            k, v = line.split(" = ")
            ns[k] = int(v)
    n = spec.n
    nr = n + spec.n_inputs
    parts = [prelude()]
    parts.append(_Func(fs["prepare"], "code").text("static int prepare(const double *p, double *pp)"))
    parts.append(
        _Func(fs["timeblock"], "tuple").text(
            "static inline __attribute__((always_inline)) int timeblock(double t, const double *p, const double *pp, "
            "double *s, double *out)"
        )
    )
    rhs = _Func(fs["_rhs"], "code_tuple", nr)
    # inlined into the stages when small (no call, as numba's forceinline); a large closed loop is
    # called (five inlined copies of the bicycle's multiply gcc's compile time and slow the
    # rollout down through instruction-cache misses)
    inline = "inline __attribute__((always_inline))" if len(rhs.body) <= INLINE_MAX_LINES else "__attribute__((noinline))"
    parts.append(
        rhs.text(
            f"static {inline} int rhs_(double t, const double *T, const double *z, const double *p,"
            " const double *pp, double *out)"
        )
    )
    parts.append(
        _Func(fs["outputs"], "tuple").text(
            "static int outputs(double t, const double *T, const double *z, const double *p, double *out)"
        )
    )
    parts.append(_Func(fs["posres"], "tuple").text("static int posres(double t, const double *z, const double *p, double *out)"))
    parts.append(_run_c(Layout.of(spec), spec.tableau, ns["NT"], ns["NPP"]))
    return "\n".join(parts)
