"""The closed loop of :func:`ukdyn.control.rollout` as one compiled loop (its text is copied into a
generated module).

Written here as ordinary Python (``_jit`` is the identity), so that it is linted and can be read
next to :mod:`ukdyn.control.closed_loop` and :mod:`ukdyn.control.sampled`, whose semantics it
follows statement by statement; :func:`source` gives the text that :mod:`ukdyn.fast.study.engine`
puts into a module of the private kernel cache, where ``_jit`` is numba's and the names below that
are None here are bound to the compiled plant and controller kernels before the first call.

The compiled law is not bound: it is the argument ``law_rhs`` of :func:`rollout_kernel`, a numba
first-class function of the signature ``LAW_SIGNATURE`` of :mod:`ukdyn.fast.study.engine` (called
through its address), so that one compiled loop per plant serves every law.

Time-only values are read from tables on the half-step grid t0 + j Δt/2: stage s of step k is
row j = 2k + (0, 1, 1, 2)[s].
"""

import inspect
import math

import numpy as np

__all__ = ["source", "KIND_LAW", "KIND_SAMPLED_LAW", "KIND_SAMPLED_LQR", "KIND_PORT", "KIND_SAMPLED_PORT"]

KIND_LAW = 0
"""A continuous law u(t, q, q') evaluated at every stage (the compiled tracking law)."""
KIND_SAMPLED_LAW = 1
"""SampledFeedback of a compiled tracking law."""
KIND_SAMPLED_LQR = 2
"""SampledFeedback of an LQR gain schedule (tables)."""
KIND_PORT = 3
"""A continuous controller ported to numba (``_port_law``)."""
KIND_SAMPLED_PORT = 4
"""SampledFeedback of a law ported to numba (``_port_law``)."""

ST_DIVERGED = -2
ST_FAILED = -1
ST_NON_FINITE = 6
ST_BLOWUP = 7

# bound in the generated module before the first call (plant and controller kernels)
_plant_rhs = None
_plant_jac = None
_plant_cforce = None
_port_law = None
_bound_cap = None
_bound_scale = None


def _jit(f):
    return f


@_jit
def _no_law_rhs(t, z, p, pp, s, out, u):
    """The ``law_rhs`` of a controller without a compiled law (never called by its kinds); returns int64,
    as a law's ``rhs`` (not numba's literal type of a constant), to share the loop's argument type."""
    return np.int64(ST_FAILED)


@_jit
def _no_port_law(t, j, zz, TAB, PRM, u):
    """Placeholder of ``_port_law`` in an engine without ported controllers."""
    return ST_FAILED


@_jit
def _no_bound_cap(raw, uf, speed, BPRM, out):
    """Placeholder of ``_bound_cap``: the correction as it is."""
    for i in range(raw.size):
        out[i] = raw[i]


@_jit
def _no_bound_scale(uf, du, BPRM, out):
    """Placeholder of ``_bound_scale``: the correction as it is."""
    for i in range(du.size):
        out[i] = du[i]


@_jit
def _row(k, s):
    """Row of stage s of step k on the half-step grid."""
    if s == 0:
        return 2 * k
    if s == 3:
        return 2 * k + 2
    return 2 * k + 1


@_jit
def _stage_time(tk, h, s):
    if s == 0:
        return tk
    if s == 3:
        return tk + h
    return tk + 0.5 * h


@_jit
def _continuous(kind, law_rhs, t, j, zz, lp, lpp, ls, TAB, PRM, u):
    """u(t, q, q') of a continuous law at state zz (row j of the tables); returns an error code."""
    if kind == KIND_LAW or kind == KIND_SAMPLED_LAW:
        out = np.empty(zz.size)
        return law_rhs(t, zz, lp, lpp, ls, out, u)
    return _port_law(t, j, zz, TAB, PRM, u)


@_jit
def _apply(j, held, FF, bflag, BPRM, u):
    """SampledFeedback.apply: u_ff(row j) + Δu (scaled to the authority left under a declared limit)."""
    nu = u.size
    if bflag == 0:
        for i in range(nu):
            u[i] = FF[j, i] + held[i]
        return
    du = np.empty(nu)
    uf = np.empty(nu)
    for i in range(nu):
        uf[i] = FF[j, i]
    _bound_scale(uf, held, BPRM, du)
    for i in range(nu):
        u[i] = uf[i] + du[i]


@_jit
def _sample(kind, law_rhs, k, t0, dt, zh, dc, pend, npend, p_mod, lp, lpp, ls, FF, UFL, KT, ZR, TAB, PRM, bflag, BPRM, SPD, du):
    """SampledFeedback.sample at step k on the estimate zh, with the declared delay dc (prediction by
    the nominal plant with the pending corrections ``pend[:npend]``, oldest first); returns a code."""
    n2 = zh.size
    nu = du.size
    tk = t0 + dt * k
    z = zh.copy()
    tl = tk
    if dc > 0:
        h = dt
        f0 = np.zeros(n2 // 2)
        uu = np.empty(nu)
        corr = np.empty(nu)
        uf = np.empty(nu)
        k1 = np.empty(n2)
        k2 = np.empty(n2)
        k3 = np.empty(n2)
        k4 = np.empty(n2)
        zs = np.empty(n2)
        for jj in range(dc):
            gi = jj - (dc - npend)  # index into pend (< 0: no correction in the pipe yet)
            tj = tk + jj * h
            for s in range(4):
                tt = _stage_time(tj, h, s)
                for i in range(n2):
                    if s == 0:
                        zs[i] = z[i]
                    elif s == 1:
                        zs[i] = z[i] + 0.5 * h * k1[i]
                    elif s == 2:
                        zs[i] = z[i] + 0.5 * h * k2[i]
                    else:
                        zs[i] = z[i] + h * k3[i]
                r = _row(k + jj, s)
                for i in range(nu):
                    uf[i] = FF[r, i]
                if gi < 0:
                    for i in range(nu):
                        uu[i] = uf[i]
                elif bflag == 0:
                    for i in range(nu):
                        uu[i] = uf[i] + pend[gi, i]
                else:
                    _bound_scale(uf, pend[gi], BPRM, corr)
                    for i in range(nu):
                        uu[i] = uf[i] + corr[i]
                kk = k1 if s == 0 else (k2 if s == 1 else (k3 if s == 2 else k4))
                if not _plant_rhs(tt, zs, uu, p_mod, f0, kk):
                    return ST_FAILED
            for i in range(n2):
                z[i] = z[i] + h / 6.0 * (k1[i] + 2 * k2[i] + 2 * k3[i] + k4[i])
        tl = tk + dc * dt
    jl = 2 * (k + dc)
    ul = np.empty(nu)
    if kind == KIND_SAMPLED_LQR:
        for a in range(nu):
            s_ = 0.0
            for i in range(n2):
                s_ += KT[jl, a, i] * (z[i] - ZR[jl, i])
            ul[a] = UFL[jl, a] - s_
    else:
        code = _continuous(kind, law_rhs, tl, jl, z, lp, lpp, ls, TAB, PRM, ul)
        if code != 0:
            return code
    if bflag == 0:
        for a in range(nu):
            du[a] = ul[a] - FF[jl, a]
        return 0
    raw = np.empty(nu)
    uf = np.empty(nu)
    for a in range(nu):
        raw[a] = ul[a] - FF[jl, a]
        uf[a] = FF[jl, a]
    _bound_cap(raw, uf, SPD[jl], BPRM, du)
    return 0


@_jit
def _actuate(ud, has_lim, lim, u):
    """Clip at the torque limit; True when a channel saturated (np.clip's comparison, NaN counts)."""
    sat = False
    for i in range(ud.size):
        v = ud[i]
        if has_lim:
            if v > lim:
                v = lim
            elif v < -lim:
                v = -lim
            if v != ud[i] or ud[i] != ud[i]:
                sat = True
        u[i] = v
    return sat


@_jit
def _push(tt, zz, w, has_w, ext, has_ext, p_true, out):
    """The constrained part of the external and process forces at (tt, zz); False when none."""
    n = out.size
    if not has_w and not has_ext:
        for i in range(n):
            out[i] = 0.0
        return True
    f = np.zeros(n)
    if has_ext:
        th = zz[2]
        f[0] = ext[0]
        f[1] = ext[1]
        f[2] = ext[2] * (-math.sin(th) * ext[0] + math.cos(th) * ext[1])
        if has_w:
            for i in range(n):
                f[i] = f[i] + w[i]
    else:
        for i in range(n):
            f[i] = w[i]
    return _plant_cforce(tt, zz, f, p_true, out)


@_jit
def _finite(x):
    for i in range(x.size):
        if not math.isfinite(x[i]):
            return False
    return True


@_jit
def _norm(x):
    s = 0.0
    for i in range(x.size):
        s += x[i] * x[i]
    return math.sqrt(s)


@_jit
def _solve_cols(S, B, X):
    """X = S⁻¹ B (S small, LU with partial pivoting per column); False for a zero pivot."""
    m = S.shape[0]
    a = np.empty((m, m))
    b = np.empty(m)
    for c in range(B.shape[1]):
        for i in range(m):
            b[i] = B[i, c]
            for j in range(m):
                a[i, j] = S[i, j]
        for cc in range(m):
            piv = cc
            big = abs(a[cc, cc])
            for r in range(cc + 1, m):
                if abs(a[r, cc]) > big:
                    big = abs(a[r, cc])
                    piv = r
            if big == 0.0:
                return False
            if piv != cc:
                for j in range(m):
                    tmp = a[cc, j]
                    a[cc, j] = a[piv, j]
                    a[piv, j] = tmp
                tmp = b[cc]
                b[cc] = b[piv]
                b[piv] = tmp
            for r in range(cc + 1, m):
                f = a[r, cc] / a[cc, cc]
                if f != 0.0:
                    for j in range(cc + 1, m):
                        a[r, j] -= f * a[cc, j]
                    b[r] -= f * b[cc]
        for cc in range(m - 1, -1, -1):
            s = b[cc]
            for j in range(cc + 1, m):
                s -= a[cc, j] * b[j]
            b[cc] = s / a[cc, cc]
        for i in range(m):
            X[i, c] = b[i]
    return True


@_jit
def _ekf(tk, dt, zh0, u, p_mod, P, Qd, zhp, z, y_on, sidx, sigma, noise_row, bias, out):
    """Predict P with Φ = I + JΔt + (JΔt)²/2 at the step start, then the pose update of zhp
    (Joseph form, symmetrized) when the sensor is active; the new estimate into out, P in place."""
    n2 = zh0.size
    J = np.empty((n2, n2))
    _plant_jac(tk, zh0, u, p_mod, J)
    for i in range(n2):
        for j in range(n2):
            J[i, j] = J[i, j] * dt
    Phi = np.empty((n2, n2))
    for i in range(n2):
        for j in range(n2):
            s = 0.0
            for l in range(n2):
                s += (0.5 * J[i, l]) * J[l, j]
            Phi[i, j] = ((1.0 if i == j else 0.0) + J[i, j]) + s
    T = Phi @ P
    Pn = T @ Phi.T
    for i in range(n2):
        for j in range(n2):
            P[i, j] = Pn[i, j] + Qd[i, j]
    if not y_on:
        for i in range(n2):
            out[i] = zhp[i]
        return True
    m = sidx.size
    S = np.empty((m, m))
    HP = np.empty((m, n2))
    for a in range(m):
        for j in range(n2):
            HP[a, j] = P[sidx[a], j]
        for b in range(m):
            S[a, b] = P[sidx[a], sidx[b]] + (sigma[a] ** 2 if a == b else 0.0)
    X = np.empty((m, n2))
    if not _solve_cols(S, HP, X):
        return False
    r = np.empty(m)
    for a in range(m):
        r[a] = ((z[sidx[a]] + noise_row[a] * sigma[a]) + bias[a]) - zhp[sidx[a]]
    for i in range(n2):
        s = 0.0
        for a in range(m):
            s += X[a, i] * r[a]
        out[i] = zhp[i] + s
    IKH = np.empty((n2, n2))
    for i in range(n2):
        for j in range(n2):
            IKH[i, j] = 1.0 if i == j else 0.0
        for a in range(m):
            IKH[i, sidx[a]] -= X[a, i]
    Pj = (IKH @ P) @ IKH.T
    for i in range(n2):
        for j in range(n2):
            s = 0.0
            for a in range(m):
                s += (X[a, i] * sigma[a] ** 2) * X[a, j]
            Pj[i, j] += s
    for i in range(n2):
        for j in range(n2):
            P[i, j] = 0.5 * (Pj[i, j] + Pj[j, i])
    return True


@_jit
def rollout_kernel(
    kind,
    law_rhs,
    N,
    t0,
    dt,
    d,
    dc,
    wants_pending,
    z0,
    zh0,
    est,
    P,
    Qd,
    p_true,
    p_mod,
    lp,
    lpp,
    ls,
    FF,
    UFL,
    KT,
    ZR,
    TAB,
    PRM,
    has_ff,
    bflag,
    BPRM,
    SPD,
    sidx,
    sigma,
    every,
    noise,
    bias,
    W,
    has_w,
    ext,
    has_ext,
    lim,
    has_lim,
    RP,
    div_err,
    has_div,
    div_torque,
    blowup,
    has_blowup,
    Z,
    ZH,
    U,
    UD,
    SAT,
    info,
):
    """One closed-loop rollout (ukdyn.control.rollout); returns (status code, step)."""
    n2 = z0.size
    n = n2 // 2
    nu = U.shape[1]
    sampled = kind == KIND_SAMPLED_LAW or kind == KIND_SAMPLED_LQR or kind == KIND_SAMPLED_PORT
    z = z0.copy()
    zh = zh0.copy()
    L = d if d > 1 else 1
    helds = np.zeros((L, nu))
    nh = 0
    held = np.zeros(nu)
    pend = np.zeros((dc if dc > 0 else 1, nu))
    issued = np.zeros((d + 1, 4, nu))
    u_first = np.zeros(nu)
    ud = np.empty(nu)
    ua = np.empty(nu)
    u = np.empty(nu)
    uu = np.empty(nu)
    udem = np.empty(nu)
    fz = np.empty(n)
    f0 = np.zeros(n)
    y = np.empty(2 * n2)
    ks = np.empty((4, 2 * n2))
    ys = np.empty(2 * n2)
    zn = np.empty(n2)
    z_limit = blowup * max(1.0, _norm(z))
    h = dt
    for k in range(N + 1):
        tk = t0 + dt * k
        for i in range(n2):
            Z[k, i] = z[i]
            ZH[k, i] = zh[i]
        if has_div:
            e_k = math.hypot(z[0] - RP[k, 0], z[1] - RP[k, 1])
            if not e_k <= div_err:
                info[0] = e_k
                info[2] = 1.0
                return ST_DIVERGED, k
        if sampled:
            if not _finite(zh):
                return ST_NON_FINITE, k
            npend = 0
            if wants_pending and dc > 0:
                avail = nh if nh < L else L
                npend = avail if avail < dc else dc
                for g in range(npend):
                    src = nh - npend + g  # oldest first among the last npend of the ring
                    for i in range(nu):
                        pend[g, i] = helds[src % L, i]
            code = _sample(
                kind,
                law_rhs,
                k,
                t0,
                dt,
                zh,
                dc,
                pend,
                npend,
                p_mod,
                lp,
                lpp,
                ls,
                FF,
                UFL,
                KT,
                ZR,
                TAB,
                PRM,
                bflag,
                BPRM,
                SPD,
                held,
            )
            if code != 0:
                return code, k
            for i in range(nu):
                helds[nh % L, i] = held[i]
            nh += 1
            _apply(2 * k + 2 * dc, held, FF, bflag, BPRM, ud)
        else:
            code = _continuous(kind, law_rhs, tk, 2 * k, zh, lp, lpp, ls, TAB, PRM, ud)
            if code != 0:
                return code, k
        if d and k == 0:
            for i in range(nu):
                u_first[i] = ud[i]
        if not d:
            for i in range(nu):
                ua[i] = ud[i]
        elif k >= d:
            for i in range(nu):
                ua[i] = issued[(k - d) % (d + 1), 0, i]
        elif has_ff:
            for i in range(nu):
                ua[i] = FF[2 * k, i]
        else:
            for i in range(nu):
                ua[i] = u_first[i]
        s_ = _actuate(ua, has_lim, lim, u)
        for i in range(nu):
            U[k, i] = u[i]
            UD[k, i] = ud[i]
        SAT[k] = s_
        if not (_finite(z) and _finite(zh) and _finite(u)):
            return ST_NON_FINITE, k
        mx = 0.0
        for i in range(nu):
            a = abs(ud[i])
            if a != a:
                mx = a
                break
            if a > mx:
                mx = a
        if mx > div_torque:
            info[0] = mx
            info[2] = 2.0
            return ST_DIVERGED, k
        if has_blowup:
            nz = _norm(z)
            if not nz <= z_limit:
                info[0] = nz
                info[1] = z_limit
                return ST_BLOWUP, k
        if k == N:
            break
        # RK4 of the plant (and of the estimate, driven by the same input)
        m2 = 2 * n2 if est else n2
        for i in range(n2):
            y[i] = z[i]
            if est:
                y[n2 + i] = zh[i]
        w = W[k] if has_w else f0
        for s in range(4):
            tt = _stage_time(tk, h, s)
            for i in range(m2):
                if s == 0:
                    ys[i] = y[i]
                elif s == 1:
                    ys[i] = y[i] + 0.5 * h * ks[0, i]
                elif s == 2:
                    ys[i] = y[i] + 0.5 * h * ks[1, i]
                else:
                    ys[i] = y[i] + h * ks[2, i]
            zt = ys[:n2]
            zc = ys[n2:m2] if est else zt
            j = _row(k, s)
            if sampled:
                _apply(j + 2 * dc, held, FF, bflag, BPRM, udem)
            else:
                code = _continuous(kind, law_rhs, tt, j, zc, lp, lpp, ls, TAB, PRM, udem)
                if code != 0:
                    return code, k
            if d:
                for i in range(nu):
                    issued[k % (d + 1), s, i] = udem[i]
                if k >= d:
                    for i in range(nu):
                        udem[i] = issued[(k - d) % (d + 1), s, i]
                elif has_ff:
                    for i in range(nu):
                        udem[i] = FF[j, i]
                else:
                    for i in range(nu):
                        udem[i] = u_first[i]
            _actuate(udem, has_lim, lim, uu)
            if not _push(tt, zt, w, has_w, ext, has_ext, p_true, fz):
                return ST_FAILED, k
            kr = ks[s]
            if not _plant_rhs(tt, zt, uu, p_true, fz, kr[:n2]):
                return ST_FAILED, k
            if est:
                if not _plant_rhs(tt, zc, uu, p_mod, f0, kr[n2:m2]):
                    return ST_FAILED, k
        for i in range(m2):
            y[i] = y[i] + h / 6.0 * (ks[0, i] + 2 * ks[1, i] + 2 * ks[2, i] + ks[3, i])
        if not est:
            for i in range(n2):
                z[i] = y[i]
                zh[i] = y[i]
        else:
            for i in range(n2):
                z[i] = y[i]
            y_on = (k + 1) % every == 0
            if not _ekf(tk, dt, ZH[k], u, p_mod, P, Qd, y[n2:m2], z, y_on, sidx, sigma, noise[k + 1], bias, zn):
                return ST_FAILED, k
            for i in range(n2):
                zh[i] = zn[i]
    return 0, N


_FUNCTIONS = (
    _no_law_rhs,
    _no_port_law,
    _no_bound_cap,
    _no_bound_scale,
    _row,
    _stage_time,
    _continuous,
    _apply,
    _sample,
    _actuate,
    _push,
    _finite,
    _norm,
    _solve_cols,
    _ekf,
    rollout_kernel,
)


def source() -> str:
    """The text of the loop's functions (with their ``@_jit`` decorators) and its constants."""
    consts = [
        f"{nm} = {globals()[nm]!r}"
        for nm in (
            "KIND_LAW",
            "KIND_SAMPLED_LAW",
            "KIND_SAMPLED_LQR",
            "KIND_PORT",
            "KIND_SAMPLED_PORT",
            "ST_DIVERGED",
            "ST_FAILED",
            "ST_NON_FINITE",
            "ST_BLOWUP",
        )
    ]
    return "\n".join(consts) + "\n\n" + "\n\n".join(inspect.getsource(f) for f in _FUNCTIONS)
