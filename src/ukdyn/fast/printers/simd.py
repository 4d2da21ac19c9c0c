"""The SIMD batch kernel: ``_vrhs`` (the closed loop on the lanes), ``_runv`` (one chunk of
``VW`` rollouts) and ``_vfix`` (flagged lanes redone by the scalar ``_rhs``).

Every RK stage runs as loops over the lanes of straight-line code on rows of one local flat
buffer (:class:`~ukdyn.fast.layout.ChunkLayout`; LLVM proves the rows disjoint and vectorizes
across the lanes), with the same operations in the same order as ``_run``.

A lane whose scalar code would fail or take the pseudoinverse fallback is flagged (row FL)
and that stage is redone by the scalar ``_rhs`` (``_vfix``); a failure there, in ``prepare``
or a non-finite state marks the rollout (row BAD), which the batch reruns alone with ``_run``
(error code and step).  The time-only values are evaluated once per chunk when they use no
parameter (else per lane).
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from typing import Sequence

from ...integrators import ButcherTableau
from .. import _emit as E
from ..layout import VW, ChunkLayout, Layout, chunk_layout
from .closed_loop import VectorBody
from .rk import qnorm, rk_constants, stage_sum

__all__ = ["vector_source"]

# calls that LLVM vectorizes (vsqrtpd, vandpd); any other function (sin, cos, exp, pow, ...) of the
# state is evaluated lane by lane in a loop of its own before the vector loop
_SCALAR_CALL = re.compile(r"math\.(?!sqrt\b|fabs\b)\w+\(|\*\*\s*\(")
_ASSIGN = re.compile(r"^([A-Za-z_][A-Za-z_0-9]*) = (.*)$")


def _at(row: int, lane: str = "l") -> str:
    return f"B[{row * VW} + {lane}]"


def _lane_loop(lines: Sequence[str], indent: str = "    ") -> list[str]:
    return [f"{indent}for l in range({VW}):"] + [f"{indent}    {x}" for x in lines]


def _flat_loop(nrows: int, *lines: str) -> list[str]:
    """``lines`` (in ``B[<row offset> + k]``) for k over ``nrows`` consecutive rows x the lanes, in
    ``_runv``'s step loop."""
    return [f"        for k in range({nrows * VW}):"] + [f"            {x}" for x in lines]


@dataclass(frozen=True)
class _LaneSplit:
    """The vector text split into the lane-by-lane loop (scalar calls and what they need) and the
    vector loop; ``cross`` are the names defined by the first and used by the second."""

    scalar_lines: list[str]
    vector_lines: list[str]
    scalar_ids: set[str]
    vector_ids: set[str]
    cross: list[str]


def _split_lanes(vec: VectorBody) -> _LaneSplit:
    parsed = []
    for x in vec.lines:
        m = _ASSIGN.match(x)
        if m is None:
            raise AssertionError(f"vector text is not a flat assignment: {x!r}")
        parsed.append((m.group(1), m.group(2), set(E._IDENT.findall(m.group(2)))))
    # lines of the lane-by-lane loop: the scalar calls and what they depend on
    need: set[str] = set()
    scal = [False] * len(parsed)
    for idx in reversed(range(len(parsed))):
        nm, ex, ids = parsed[idx]
        if _SCALAR_CALL.search(ex) or nm in need:
            scal[idx] = True
            need |= ids
    defined_s = {parsed[i][0] for i in range(len(parsed)) if scal[i]}
    used_v = set().union(*(parsed[i][2] for i in range(len(parsed)) if not scal[i])) | set(vec.qdd)
    s_lines = [f"{nm} = {ex}" for (nm, ex, _), sc in zip(parsed, scal) if sc]
    v_lines = [f"{nm} = {ex}" for (nm, ex, _), sc in zip(parsed, scal) if not sc]
    s_ids = set().union(*(ids for (_, _, ids), sc in zip(parsed, scal) if sc)) if s_lines else set()
    return _LaneSplit(
        scalar_lines=s_lines, vector_lines=v_lines, scalar_ids=s_ids, vector_ids=used_v, cross=sorted(defined_s & used_v)
    )


def _time_keys(tab: ButcherTableau) -> list[int | str]:
    """Stage times with their own time-only values: "A" (t_n), then the first stage of each distinct
    nonzero c."""
    _, _, first = rk_constants(tab)
    return ["A"] + [i for c, i in sorted(first.items()) if c != 0.0]


def vector_source(layout: Layout, tab: ButcherTableau, vec: VectorBody) -> str:
    """Source of ``_vrhs``, ``_runv`` and ``_vfix`` (see the module docstring)."""
    split = _split_lanes(vec)
    ch = chunk_layout(
        layout,
        stages=tab.stages,
        n_hoisted=len(vec.hoisted),
        cross=split.cross,
        n_time=vec.nt,
        shared_time=vec.shared_time,
        time_keys=_time_keys(tab),
    )
    return _vrhs_source(layout, vec, ch, split) + "\n\n\n" + _runv_source(layout, tab, vec, ch) + _vfix_source(layout, vec, ch)


def _vrhs_source(layout: Layout, vec: VectorBody, ch: ChunkLayout, split: _LaneSplit) -> str:
    """``_vrhs``: q'' of the closed loop on the lanes."""
    n = layout.n
    # inputs of the closed loop by name
    src: dict[str, str] = {}
    for i in range(n):
        src[f"_q{i}"], src[f"_v{i}"] = _at(ch.Y[i]), _at(ch.Y[n + i])
    for j in range(layout.n_params):
        src[f"_p{j}"] = _at(ch.PR[j])
    for k, nm in enumerate(vec.hoisted):
        src[nm] = _at(ch.PPR[k])
    src["_t"] = "t"
    for k in range(vec.nt):
        src[f"_T{k}"] = f"T[{k}]" if vec.shared_time else _at(ch.TR[k])

    def loads(ids: set[str]) -> list[str]:
        return [f"{nm} = {src[nm]}" for nm in sorted(ids) if nm in src]

    body = [
        "@_jit",
        "def _vrhs(B, t, T):",
        (
            f"    \"\"\"q'' of the closed loop on the {VW} lanes: state rows Y, q'' into rows QD; row FL flags the\n"
            "    lanes that the scalar ``_rhs`` must redo (failure or fallback); returns their number.\"\"\""
        ),
        "    nfl = 0",
    ]
    if split.scalar_lines:
        body += _lane_loop(loads(split.scalar_ids) + split.scalar_lines + [f"{_at(ch.CR[nm])} = {nm}" for nm in split.cross])
    for nm in split.cross:
        src[nm] = _at(ch.CR[nm])
    v_ids = split.vector_ids - {E.OK}
    vl = loads(v_ids) + [f"{E.OK} = True"] + split.vector_lines
    vl += [f"{_at(ch.QD[r])} = {vec.qdd[r]}" for r in range(n)]
    vl.append(f"{_at(ch.FL)} = 0.0 if {E.OK} else 1.0")
    vl.append(f"nfl += 0 if {E.OK} else 1")
    body += _lane_loop(vl) + ["    return nfl"]
    return "\n".join(body)


def _runv_source(layout: Layout, tab: ButcherTableau, vec: VectorBody, ch: ChunkLayout) -> str:
    """``_runv``: the stages of ``_run`` as loops over the lanes."""
    n = layout.n
    nz = layout.nz
    ny = layout.n_outputs
    st = tab.stages
    shared = vec.shared_time
    X, Y, K, QD, TR, TB = ch.X, ch.Y, ch.K, ch.QD, ch.TR, ch.TB
    consts, cs, first = rk_constants(tab)
    one = first.get(1.0)
    L = [
        "@_jit",
        "def _runv(Z0, P, S0, t0, dt, nsteps, Zf, acc, status, b0, nl):",
        (
            f"    \"\"\"Rollouts b0 .. b0 + nl - 1 (nl <= {VW}; the other lanes repeat b0) on the lanes;\n"
            "    status 0, or 1 where the rollout must be rerun by ``_run``.\"\"\""
        ),
        f"    B = np.zeros({ch.rows * VW})",
        f"    PL = np.empty(({VW}, P.shape[1]))",
        f"    PP = np.zeros(({VW}, NPP))",
        f"    SS = np.empty(({VW}, 2))",
        f"    for l in range({VW}):",
        "        b = b0 + l if l < nl else b0",
        "        for j in range(P.shape[1]):",
        "            PL[l, j] = P[b, j]",
        "        SS[l, 0] = S0[0]",
        "        SS[l, 1] = S0[1]",
        "        if prepare(PL[l], PP[l]) != 0:",
        f"            {_at(ch.BAD)} = 1.0",
    ]
    # rows of one kind are consecutive (``chunk_layout``): copies are loops over the rows, not unrolled lines
    for rs, arr in ((ch.PR, "PL[l, j]"), (ch.PPR, "PP[l, j]"), (X, "Z0[b, j]")):
        if rs:
            L += [f"        for j in range({len(rs)}):", f"            B[{rs[0] * VW} + {VW} * j + l] = {arr}"]
    L += [f"        {_at(ch.LIM)} = BLOWUP2 * max(1.0, {' + '.join(f'Z0[b, {r}] * Z0[b, {r}]' for r in range(nz))})"]
    nf = layout.n_residuals
    if nf:
        L += [f"        _f0 = posres(t0, ({', '.join(f'Z0[b, {r}]' for r in range(nz))},), PL[l])"]
        L += [f"        {_at(ch.F0[k])} = _f0[{k}]" for k in range(nf)]
        L += [f"        {_at(ch.F0[nf])} = DRIFT_TOL * max(1.0, {qnorm(n, 'Z0[b, {i}]')})"]
    L += consts
    w = L.append

    def tvar(key: int | str) -> str:
        return "TA" if key == "A" else f"T{key}"

    def timeblock(name: int | str, tname: str, ind: str) -> None:
        if shared:
            w(f"{ind}{tvar(name)} = timeblock({tname}, PL[0], PP[0], SS[0])")
        else:
            L.extend(
                _lane_loop(
                    [f"_tb = timeblock({tname}, PL[l], PP[l], SS[l])"] + [f"{_at(r)} = _tb[{k}]" for k, r in enumerate(TB[name])],
                    ind,
                )
            )

    def tvalue(name: int | str) -> str:
        return tvar(name) if shared else f"({''.join(_at(r) + ', ' for r in TB[name])})"

    timeblock("A", "t0", "    ")
    w("    for n in range(nsteps):")
    w("        t = t0 + dt * n")
    for c, i in sorted(first.items()):
        if c != 0.0:
            w(f"        tc{i} = t + hc{i}")
            timeblock(i, f"tc{i}", "        ")
    for i in range(st):
        terms = [j for j in range(i) if tab.a[i, j] != 0.0]
        tname, tkey = ("t", "A") if cs[i] == 0.0 else (f"tc{first[cs[i]]}", first[cs[i]])
        copy = [] if shared else [f"{_at(TR[k])} = {_at(r)}" for k, r in enumerate(TB[tkey])]
        # the stage sum of every row in one loop over rows x lanes (the same operations as row by row)
        L += _flat_loop(
            nz,
            f"B[{Y[0] * VW} + k] = " + stage_sum(f"B[{X[0] * VW} + k]", f"ha{i}", [(j, f"B[{K[j][0] * VW} + k]") for j in terms]),
        )
        if copy:
            L += _lane_loop(copy, "        ")
        targs = f"B, {tname}, {tvar(tkey) if shared else '(0.0,)'}"
        w(f"        if _vrhs({targs}) != 0:")
        w(f"            _vfix({targs}, PL, PP)")
        L += _flat_loop(n, f"B[{K[i][0] * VW} + k] = B[{Y[n] * VW} + k]", f"B[{K[i][n] * VW} + k] = B[{QD[0] * VW} + k]")
    bs = [i for i in range(st) if tab.b[i] != 0.0]
    L += _flat_loop(
        nz, f"B[{X[0] * VW} + k] = " + stage_sum(f"B[{X[0] * VW} + k]", "hb", [(i, f"B[{K[i][0] * VW} + k]") for i in bs])
    )
    # blown up or NaN/inf (the comparison is False for both): rerun alone by _run for its code 6 or 7
    L += _lane_loop(
        [
            f"{_at(ch.BAD)} = {_at(ch.BAD)} + (0.0 if "
            f"{' + '.join(f'{_at(X[r])} * {_at(X[r])}' for r in range(nz))} <= {_at(ch.LIM)} else 1.0)"
        ],
        "        ",
    )
    if nf:  # constraint drift (code 8 in the rerun)
        xs_ = ", ".join(_at(X[r]) for r in range(nz))
        dterms = [f"abs(_fv[{k}] - {_at(ch.F0[k])})" for k in range(nf)]
        dr = dterms[0] if nf == 1 else f"max({', '.join(dterms)})"
        L += _lane_loop(
            [
                f"_fv = posres(t0 + dt * (n + 1), ({xs_},), PL[l])",
                f"{_at(ch.BAD)} = {_at(ch.BAD)} + (0.0 if {dr} <= {_at(ch.F0[nf])} else 1.0)",
            ],
            "        ",
        )
    w("        tn = t0 + dt * (n + 1)")
    if one is not None:
        w(f"        if tn == tc{one}:")
        if shared:
            w(f"            TA = T{one}")
        else:
            L.extend(_lane_loop([f"{_at(a)} = {_at(b)}" for a, b in zip(TB["A"], TB[one])], "            "))
        w("        else:")
        timeblock("A", "tn", "            ")
    else:
        timeblock("A", "tn", "        ")
    if ny:
        xs = ", ".join(_at(r) for r in X)
        L += _lane_loop(
            [f"{', '.join(f'o{r}' for r in range(ny))}, = outputs(tn, {tvalue('A')}, ({xs},), PL[l])"]
            + [f"{_at(ch.ACC[r])} += o{r} * o{r}" for r in range(ny)],
            "        ",
        )
    w("        nbad = 0")
    L += _lane_loop([f"if {_at(ch.BAD)} != 0.0:", "    nbad += 1"], "        ")
    w(f"        if nbad == {VW}:")
    w("            break")
    w("    for l in range(nl):")
    w("        b = b0 + l")
    w(f"        status[b] = 0 if {_at(ch.BAD)} == 0.0 else 1")
    for rs, arr in ((X, "Zf[b, j]"), (ch.ACC, "acc[b, j]")):
        if rs:
            L += [f"        for j in range({len(rs)}):", f"            {arr} = B[{rs[0] * VW} + {VW} * j + l]"]
    w("    return 0")
    return "\n".join(L)


def _vfix_source(layout: Layout, vec: VectorBody, ch: ChunkLayout) -> str:
    """``_vfix``: the lanes flagged by ``_vrhs`` (pseudoinverse fallback; or the failure, rerun by
    ``_run``) by the scalar closed loop."""
    n = layout.n
    res = ", ".join(["_code"] + [f"_a{r}" for r in range(n)] + [f"_u{j}" for j in range(layout.n_inputs)])
    tv = "T" if vec.shared_time else f"({''.join(_at(r) + ', ' for r in ch.TR)})"
    F = [
        "",
        "",
        "@_jit",
        "def _vfix(B, t, T, PL, PP):",
        "    \"\"\"The lanes flagged by ``_vrhs`` (row FL) by the scalar ``_rhs``; row BAD where it fails.\"\"\"",
    ]
    F += _lane_loop(
        [
            f"if {_at(ch.FL)} != 0.0:",
            f"    {res} = _rhs(t, {tv}, ({''.join(_at(r) + ', ' for r in ch.Y)}), PL[l], PP[l])",
            "    if _code != 0:",
            f"        {_at(ch.BAD)} = 1.0",
        ]
        + [f"    {_at(ch.QD[r])} = _a{r}" for r in range(n)]
    )
    F.append("    return 0")
    return "\n" + "\n".join(F) + "\n"
