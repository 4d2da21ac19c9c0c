"""The fixed-step explicit Runge–Kutta rollout ``_run`` (Eqs. (94)–(95) for RK4), and the
pieces of its text that the SIMD and C printers share (step constants, stage sums, norms)."""

from __future__ import annotations

from typing import Sequence

from ...integrators import ButcherTableau
from ..layout import Layout

__all__ = ["rk_constants", "stage_sum", "drift_expr", "qnorm", "run_source"]


def rk_constants(tab: ButcherTableau) -> tuple[list[str], list[float], dict[float, int]]:
    """Lines binding dt·a_ij (``ha{i}{j}``), dt·b_i (``hb{i}``), c_i·dt (``hc{i}``); the c_i and the
    first stage of each distinct c (the stage times evaluated by ``timeblock``)."""
    st = tab.stages
    L = [f"    ha{i}{j} = dt * {float(tab.a[i, j])!r}" for i in range(st) for j in range(i) if tab.a[i, j] != 0.0]
    L += [f"    hb{i} = dt * {float(tab.b[i])!r}" for i in range(st) if tab.b[i] != 0.0]
    cs = [float(c) for c in tab.c]
    L += [f"    hc{i} = {cs[i]!r} * dt" for i in range(st)]
    first: dict[float, int] = {}  # distinct c -> first stage with it
    for i, c in enumerate(cs):
        first.setdefault(c, i)
    return L, cs, first


def stage_sum(x: str, h: str, ks: Sequence[tuple[int, str]]) -> str:
    """``((x + h{i}·k_i) + ...)`` in the order of ``ks`` = [(i, k_i text)] (the order of :func:`rk_step`)."""
    for i, k in ks:
        x = f"({x} + {h}{i} * {k})"
    return x


def drift_expr(nf: int, value: str, ref: str) -> str:
    """max_k |value[k] - ref(k)| as text (``ref`` formats the k-th reference)."""
    terms = [f"abs({value}[{k}] - {ref.format(k=k)})" for k in range(nf)]
    return terms[0] if nf == 1 else f"max({', '.join(terms)})"


def qnorm(n: int, q: str) -> str:
    """sqrt(sum q_i²) as text; ``q`` formats the i-th coordinate."""
    return f"math.sqrt({' + '.join(f'{q.format(i=i)} * {q.format(i=i)}' for i in range(n))})"


def _record(L: list[str], row: str, nz: int, indent: str) -> None:
    """``Z[row, :] = x`` unrolled."""
    L += [f"{indent}Z[{row}, {r}] = x{r}" for r in range(nz)]


def run_source(layout: Layout, tab: ButcherTableau) -> str:
    """``_run``: fixed-step explicit RK rollout mirroring :func:`ukdyn.integrators.rk_step`
    operation by operation (same Butcher coefficients, same summation order, the same
    stage times), unrolled over the state in scalars, optionally recording Z and U.

    The time-only values are evaluated once per distinct stage time; the block at
    t_n + c dt with c = 1 is reused at the next step when t0 + (n+1) dt is the same
    number (else it is evaluated again), so the results do not change.
    """
    st = tab.stages
    n = layout.n
    nz = layout.nz
    nu = layout.n_inputs
    ny = layout.n_outputs
    L = [
        "def _run(z0, p, s, t0, dt, nsteps, Z, U, acc, record, zout):",
        "    pp = np.empty(NPP)",
        "    code = prepare(p, pp)",
        "    if code != 0:",
        "        return code, 0",
    ]
    w = L.append
    L += [f"    x{r} = z0[{r}]" for r in range(nz)] + [f"    acc{r} = acc[{r}]" for r in range(ny)]
    L.append(f"    lim2 = BLOWUP2 * max(1.0, {' + '.join(f'x{r} * x{r}' for r in range(nz))})")
    nf = layout.n_residuals
    if nf:
        L.append(f"    f0 = posres(t0, ({', '.join(f'x{r}' for r in range(nz))},), p)")
        L.append(f"    flim = DRIFT_TOL * max(1.0, {qnorm(n, 'x{i}')})")
    w("    if record:")
    _record(L, "0", nz, "        ")
    consts, cs, first = rk_constants(tab)
    L += consts
    one = first.get(1.0)
    w("    TA = timeblock(t0, p, pp, s)")
    w("    for n in range(nsteps):")
    w("        t = t0 + dt * n")
    for c, i in sorted(first.items()):
        if c != 0.0:
            w(f"        tc{i} = t + hc{i}")
            w(f"        T{i} = timeblock(tc{i}, p, pp, s)")
    for i in range(st):
        terms = [j for j in range(i) if tab.a[i, j] != 0.0]
        if terms:
            for r in range(nz):
                w(f"        y{r} = {stage_sum(f'x{r}', f'ha{i}', [(j, f'k{j}_{r}') for j in terms])}")
            ys = [f"y{r}" for r in range(nz)]
        else:
            ys = [f"x{r}" for r in range(nz)]
        tname, Tname = ("t", "TA") if cs[i] == 0.0 else (f"tc{first[cs[i]]}", f"T{first[cs[i]]}")
        res = [f"k{i}_{n + r}" for r in range(n)] + [f"u{j}" for j in range(nu)]
        w(f"        code, {', '.join(res)} = _rhs({tname}, {Tname}, ({', '.join(ys)},), p, pp)")
        w("        if code != 0:")
        w("            return code, n")
        L += [f"        k{i}_{r} = {ys[n + r]}" for r in range(n)]
        if i == 0 and nu:
            w("        if record:")
            L += [f"            U[n, {j}] = u{j}" for j in range(nu)]
    zs = [f"x{r}" for r in range(nz)]
    bs = [i for i in range(st) if tab.b[i] != 0.0]
    L += [f"        x{r} = {stage_sum(f'x{r}', 'hb', [(i, f'k{i}_{r}') for i in bs])}" for r in range(nz)]
    # ||z||² <= lim2 is False for a blown-up state and for NaN/inf: one test per step for both;
    # x * 0.0 is 0 for finite x and NaN for inf/NaN, which tells code 6 from code 7
    w(f"        if not {' + '.join(f'{z} * {z}' for z in zs)} <= lim2:")
    w(f"            if not math.isfinite({' + '.join(f'{z} * 0.0' for z in zs)}):")
    w("                return 6, n")
    w("            if record:")
    _record(L, "n + 1", nz, "                ")
    w("            return 7, n + 1")
    if nf:
        # the plant's holonomic constraints against their initial values (code 8), once per step
        w(f"        fv = posres(t0 + dt * (n + 1), ({', '.join(zs)},), p)")
        w(f"        if not {drift_expr(nf, 'fv', 'f0[{k}]')} <= flim:")
        w("            if record:")
        _record(L, "n + 1", nz, "                ")
        w("            return 8, n + 1")
    w("        if record:")
    _record(L, "n + 1", nz, "            ")
    w("        tn = t0 + dt * (n + 1)")
    if one is not None:
        w(f"        if tn == tc{one}:")
        w(f"            TA = T{one}")
        w("        else:")
        w("            TA = timeblock(tn, p, pp, s)")
    else:
        w("        TA = timeblock(tn, p, pp, s)")
    if ny:
        w(f"        {', '.join(f'o{r}' for r in range(ny))}, = outputs(tn, TA, ({', '.join(zs)},), p)")
        L += [f"        acc{r} += o{r} * o{r}" for r in range(ny)]
    if nu:
        res = [f"k0_{n + r}" for r in range(n)] + [f"u{j}" for j in range(nu)]
        w("    if record:")
        w(f"        code, {', '.join(res)} = _rhs(t0 + dt * nsteps, TA, ({', '.join(zs)},), p, pp)")
        w("        if code != 0:")
        w("            return code, nsteps")
        L += [f"        U[nsteps, {j}] = u{j}" for j in range(nu)]
    L += [f"    zout[{r}] = x{r}" for r in range(nz)] + [f"    acc[{r}] = acc{r}" for r in range(ny)]
    w("    return 0, nsteps")
    return "@_jit\n" + "\n".join(L) + "\n"
