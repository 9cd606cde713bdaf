"""Numba kernel: exact piecewise-affine integration of the nonlinear loop.

The model (see :mod:`twomass.simulate`) is affine in its five states
``x = [ω_M, ω_L, θ, x_I, z]`` inside each *mode*: dead-zone side
dz ∈ {-1, 0, +1} and limiter side sat ∈ {-1, 0, +1} (continuous controller),
or a held torque (sampled controller). Within a mode ``x' = A x + c`` is
integrated exactly: ``x(t + δ) = Φ(δ) x + Γ(δ) c`` with ``Φ = e^{Aδ}`` and
``Γ = ∫_0^δ e^{As} ds``, computed once per distinct A by scaling and squaring
(the intermediate squarings give Φ, Γ on h/2^j for a binary decomposition of
any δ; the last remainder is a short Taylor series on the vector). Stiff
observer loops are therefore integrated without any step-size restriction.

Mode switches are located as roots of the (linear in x) switching functions
θ ∓ b and T_cmd ∓ T_max by a safeguarded regula falsi on the exact flow; a
cubic Hermite test catches a function that crosses and returns within one
step. The vector field is continuous across every switch (dead zone and
limiter are continuous), so the timing tolerance enters the state squared.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

# parameter vector layout
P_JM, P_JL, P_KS, P_KP, P_KI, P_A, P_B, P_JN, P_WO, P_BL, P_LIM, P_AW, P_TS, P_REF, P_DIST, \
    P_TD, P_TEND, P_NSTEP = range(18)
N_PARAMS = 18
N_LEVELS = 60          # levels of the binary step table
N_METRICS = 8
N_REC = 8              # recorded channels: ω_M, ω_L, T_M, T_s, d̂, T_L, θ, T_cmd

_cache = dict(cache=True, nogil=True, fastmath=False)


@njit(**_cache)
def _build(p, dz, sat, held, T_hold, ref, T_L, A, c):
    """Fill A (5x5) and c (5) for one mode."""
    JM, JL, Ks = p[P_JM], p[P_JL], p[P_KS]
    a, b, Jn, wo = p[P_A], p[P_B], p[P_JN], p[P_WO]
    Kp, KI = p[P_KP], p[P_KI]
    bl, lim, aw = p[P_BL], p[P_LIM], p[P_AW]
    for i in range(5):
        c[i] = 0.0
        for j in range(5):
            A[i, j] = 0.0
    # T_cmd = g.x + g0 with g = [-a Kp - b wo Jn, 0, 0, a KI, b], g0 = a Kp ref
    g0 = a * Kp * ref
    dzon = 1.0 if dz != 0 else 0.0
    # shaft torque T_s = Ks (theta - dz bl) when engaged
    A[0, 2] = -Ks * dzon / JM
    c[0] = Ks * dz * bl / JM
    A[1, 2] = Ks * dzon / JL
    c[1] = (-Ks * dz * bl - T_L) / JL
    A[2, 0] = 1.0
    A[2, 1] = -1.0
    if held:                       # sampled controller: T_M held, controller states frozen
        c[0] += T_hold / JM
        return
    A[3, 0] = -1.0
    c[3] = ref
    if sat == 0:                   # T_M = T_cmd
        A[0, 0] += (-a * Kp - b * wo * Jn) / JM
        A[0, 3] += a * KI / JM
        A[0, 4] += b / JM
        c[0] += g0 / JM
        A[4, 0] = wo * (-a * Kp - b * wo * Jn + wo * Jn)
        A[4, 3] = wo * a * KI
        A[4, 4] = wo * (b - 1.0)
        c[4] = wo * g0
    else:                          # T_M = sat * lim
        Tm = sat * lim
        c[0] += Tm / JM
        A[4, 0] = wo * wo * Jn
        A[4, 4] = -wo
        c[4] = wo * Tm
        if aw > 0.0:               # back-calculation, tracking time Kp/KI
            k = 1.0 / (a * Kp)
            A[3, 0] += k * (a * Kp + b * wo * Jn)
            A[3, 3] += -k * a * KI
            A[3, 4] += -k * b
            c[3] += k * (Tm - g0)


@njit(inline="always", **_cache)
def _affine(M, G, x, c, out):
    """out = M x + G c (5-vectors; out may not alias x)."""
    for i in range(5):
        acc = 0.0
        for j in range(5):
            acc += M[i, j] * x[j] + G[i, j] * c[j]
        out[i] = acc


@njit(inline="always", **_cache)
def _rate(A, x, c, out):
    """out = A x + c."""
    for i in range(5):
        acc = c[i]
        for j in range(5):
            acc += A[i, j] * x[j]
        out[i] = acc


@njit(**_cache)
def _matmul(X, Y, out):
    """out = X Y (5x5)."""
    for i in range(5):
        for j in range(5):
            acc = 0.0
            for k in range(5):
                acc += X[i, k] * Y[k, j]
            out[i, j] = acc


@njit(**_cache)
def _levels(A, h, Phi, Gam):
    """Φ(h/2^j), Γ(h/2^j) for j = 0..J; returns J (‖A‖ h/2^J <= 0.5)."""
    norm = 0.0
    for i in range(5):
        s = 0.0
        for j in range(5):
            s += abs(A[i, j])
        norm = max(norm, s)
    J = 0
    while norm * h / 2.0 ** J > 0.5 and J < N_LEVELS - 1:
        J += 1
    d = h / 2.0 ** J
    # Taylor: Φ = Σ (Ad)^k/k!, Γ = d Σ (Ad)^k/(k+1)!
    P, G = Phi[J], Gam[J]
    T = np.eye(5)
    T2 = np.empty((5, 5))
    for i in range(5):
        for j in range(5):
            P[i, j] = 1.0 if i == j else 0.0
            G[i, j] = d if i == j else 0.0
    for k in range(1, 20):
        _matmul(T, A, T2)
        big = 0.0
        for i in range(5):
            for j in range(5):
                T[i, j] = T2[i, j] * (d / k)
                P[i, j] += T[i, j]
                G[i, j] += T[i, j] * (d / (k + 1))
                big = max(big, abs(T[i, j]))
        if big < 1e-18:
            break
    for j in range(J - 1, -1, -1):   # squaring: Φ(2δ) = Φ(δ)^2, Γ(2δ) = Γ(δ) + Φ(δ) Γ(δ)
        _matmul(Phi[j + 1], Gam[j + 1], Gam[j])
        Gam[j] += Gam[j + 1]
        _matmul(Phi[j + 1], Phi[j + 1], Phi[j])
    return J


@njit(inline="always", **_cache)
def _flow(x, k, A4, c, delta, h, J, Phi4, Gam4, out, y, z):
    """out = exact affine flow of x over delta (0 <= delta <= h) in mode table k."""
    for i in range(5):
        y[i] = x[i]
    rem = delta
    dj = h
    for j in range(J + 1):
        if rem >= dj * (1.0 - 1e-12):   # rounding of t_next - t must not split a full step
            for i in range(5):
                acc = 0.0
                for l in range(5):
                    acc += Phi4[k, j, i, l] * y[l] + Gam4[k, j, i, l] * c[l]
                z[i] = acc
            for i in range(5):
                y[i] = z[i]
            rem -= dj
            if rem <= 1e-15 * h:
                rem = 0.0
                break
        dj *= 0.5
    if rem > 0.0:   # ‖A‖ rem <= 0.5: Taylor series of the affine flow on the vector
        for i in range(5):
            acc = c[i]
            for l in range(5):
                acc += A4[k, i, l] * y[l]
            z[i] = acc * rem
        for i in range(5):
            y[i] += z[i]
        for n in range(2, 25):
            big, small = 0.0, 0.0
            for i in range(5):
                acc = 0.0
                for l in range(5):
                    acc += A4[k, i, l] * z[l]
                out[i] = acc * (rem / n)
            for i in range(5):
                z[i] = out[i]
                y[i] += z[i]
                big = max(big, abs(y[i]))
                small = max(small, abs(z[i]))
            if small <= 1e-17 * big:
                break
    for i in range(5):
        out[i] = y[i]


@njit(inline="always", **_cache)
def _tcmd(p, x, ref):
    a, b = p[P_A], p[P_B]
    return (a * (p[P_KP] * (ref - x[0]) + p[P_KI] * x[3])
            + b * (x[4] - p[P_WO] * p[P_JN] * x[0]))


@njit(inline="always", **_cache)
def _switch_values(p, x, ref, T_L, T_hold, dz, sat, held, out, dout):
    """Switching functions φ_k (event when φ_k goes from <= 0 to > 0) and their rates.

    k = 0: dead zone leaves the current side / enters the upper one, k = 1: enters
    the lower one, k = 2: limiter upper, k = 3: limiter lower. Inactive ones: -1, rate 0.
    """
    bl, lim = p[P_BL], p[P_LIM]
    th = x[2]
    thd = x[0] - x[1]
    for k in range(4):
        out[k] = -1.0
        dout[k] = 0.0
    if bl > 0.0:
        if dz == 0:
            out[0], dout[0] = th - bl, thd
            out[1], dout[1] = -(th + bl), -thd
        elif dz == 1:
            out[0], dout[0] = -(th - bl), -thd
        else:
            out[0], dout[0] = th + bl, thd
    if not held and lim < np.inf:
        a, b, wo, Jn, Kp, KI = p[P_A], p[P_B], p[P_WO], p[P_JN], p[P_KP], p[P_KI]
        T = _tcmd(p, x, ref)
        Tm = T if sat == 0 else sat * lim
        Ts = p[P_KS] * (th - dz * bl) if dz != 0 else 0.0
        wMd = (Tm - Ts) / p[P_JM]
        xId = ref - x[0]
        if sat != 0 and p[P_AW] > 0.0:
            xId += (Tm - T) / (a * Kp)
        zd = wo * (Tm + wo * Jn * x[0] - x[4])
        Td = a * (-Kp * wMd + KI * xId) + b * (zd - wo * Jn * wMd)
        if sat == 0:
            out[2], dout[2] = T - lim, Td
            out[3], dout[3] = -(T + lim), -Td
        elif sat == 1:
            out[2], dout[2] = -(T - lim), -Td
        else:
            out[2], dout[2] = T + lim, Td


@njit(**_cache)
def _hermite_max(f0, f1, d0, d1, dt):
    """Location and value of the interior maximum of the cubic Hermite interpolant."""
    # f(u) on u in [0,1]: h00 f0 + h10 dt d0 + h01 f1 + h11 dt d1
    m0, m1 = d0 * dt, d1 * dt
    # coefficients of f(u) = c3 u^3 + c2 u^2 + c1 u + c0
    c3 = 2 * f0 + m0 - 2 * f1 + m1
    c2 = -3 * f0 - 2 * m0 + 3 * f1 - m1
    c1 = m0
    best_u, best_f = 0.5, -np.inf
    # roots of 3 c3 u^2 + 2 c2 u + c1
    qa, qb, qc = 3 * c3, 2 * c2, c1
    cand = np.empty(2)
    n = 0
    if abs(qa) < 1e-300:
        if abs(qb) > 0:
            cand[0] = -qc / qb
            n = 1
    else:
        disc = qb * qb - 4 * qa * qc
        if disc >= 0:
            sq = math.sqrt(disc)
            cand[0] = (-qb + sq) / (2 * qa)
            cand[1] = (-qb - sq) / (2 * qa)
            n = 2
    for i in range(n):
        u = cand[i]
        if 0.0 < u < 1.0:
            fu = ((c3 * u + c2) * u + c1) * u + f0
            if fu > best_f:
                best_u, best_f = u, fu
    return best_u * dt, best_f


@njit(inline="always", **_cache)
def _advance(p, x, dt, ref, T_L, T_hold, mode, tables, A4, Phi4, Gam4, J4, h, c, key, x1, xm,
             y, z, f0, d0, f1, d1, fm, dm):
    """Integrate x over dt (<= h) in place, handling every mode switch.

    mode = [dz, sat, held]; c and key: the affine term and the (dz, sat, T_L, T_hold) it was
    built for; the rest is scratch. Returns the number of switches.
    """
    n_switch = 0
    remaining = dt
    while remaining > 0.0 and n_switch < 1000:
        dz, sat, held = mode[0], mode[1], mode[2]
        k = (2 if dz != 0 else 0) + (1 if (sat != 0 or held) else 0)
        if tables[k] == 0:                     # lazily build the step table of this A
            _build(p, 1 if dz != 0 else 0, 1 if sat != 0 else 0, held, 0.0, 0.0, 0.0, A4[k], xm)
            J4[k] = _levels(A4[k], h, Phi4[k], Gam4[k])
            tables[k] = 1
            key[0] = np.nan
        if key[0] != dz or key[1] != sat or key[2] != T_L or key[3] != T_hold:
            _build(p, dz, sat, held, T_hold, ref, T_L, A4[4], c)
            key[0], key[1], key[2], key[3] = dz, sat, T_L, T_hold
        Jk = J4[k]
        _flow(x, k, A4, c, remaining, h, Jk, Phi4, Gam4, x1, y, z)
        _switch_values(p, x, ref, T_L, T_hold, dz, sat, held, f0, d0)
        _switch_values(p, x1, ref, T_L, T_hold, dz, sat, held, f1, d1)
        # earliest event among the active switching functions
        best_t, best_k = np.inf, -1
        for e in range(4):
            if f0[e] == -1.0 and d0[e] == 0.0 and f1[e] == -1.0:
                continue                               # inactive
            lo, hi = 0.0, -1.0
            flo, fhi = f0[e], f1[e]
            if f1[e] > 0.0 and f0[e] <= 0.0:
                hi = remaining
            elif f0[e] <= 0.0 and f1[e] <= 0.0 and d0[e] > 0.0 and d1[e] < 0.0:
                tm, fmax = _hermite_max(f0[e], f1[e], d0[e], d1[e], remaining)
                if fmax > -1e-3 * (abs(f0[e]) + abs(f1[e])):
                    _flow(x, k, A4, c, tm, h, Jk, Phi4, Gam4, xm, y, z)
                    _switch_values(p, xm, ref, T_L, T_hold, dz, sat, held, fm, dm)
                    if fm[e] > 0.0:
                        hi, fhi = tm, fm[e]
            if hi < 0.0 or hi >= best_t:
                continue
            # Illinois regula falsi on [lo, hi] with the exact flow
            side = 0
            for it in range(60):
                if hi - lo <= 1e-13 * remaining:
                    break
                tt = lo - flo * (hi - lo) / (fhi - flo)
                if not (lo < tt < hi):
                    tt = 0.5 * (lo + hi)
                _flow(x, k, A4, c, tt, h, Jk, Phi4, Gam4, xm, y, z)
                _switch_values(p, xm, ref, T_L, T_hold, dz, sat, held, fm, dm)
                ft = fm[e]
                if ft > 0.0:
                    hi, fhi = tt, ft
                    if side == 1:
                        flo *= 0.5
                    side = 1
                else:
                    lo, flo = tt, ft
                    if side == -1:
                        fhi *= 0.5
                    side = -1
            best_t, best_k = hi, e
        if best_k < 0:
            for i in range(5):
                x[i] = x1[i]
            return n_switch
        _flow(x, k, A4, c, best_t, h, Jk, Phi4, Gam4, xm, y, z)
        for i in range(5):
            x[i] = xm[i]
        remaining -= best_t
        n_switch += 1
        if best_k == 0:
            mode[0] = 1 if dz == 0 else 0
        elif best_k == 1:
            mode[0] = -1
        elif best_k == 2:
            mode[1] = 1 if sat == 0 else 0
        else:
            mode[1] = -1
    return n_switch


@njit(**_cache)
def _initial_sat(p, x, ref):
    lim = p[P_LIM]
    if not lim < np.inf:
        return 0
    T = _tcmd(p, x, ref)
    if T > lim:
        return 1
    if T < -lim:
        return -1
    return 0


@njit(inline="always", **_cache)
def _record(p, x, mode, ref, T_L, T_hold, rec, i):
    Ks, bl = p[P_KS], p[P_BL]
    T = _tcmd(p, x, ref)
    if mode[2]:
        Tm = T_hold
    elif mode[1] != 0:
        Tm = mode[1] * p[P_LIM]
    else:
        Tm = T
    dz = mode[0]
    rec[0, i] = x[0]
    rec[1, i] = x[1]
    rec[2, i] = Tm
    rec[3, i] = Ks * (x[2] - dz * bl) if dz != 0 else 0.0
    rec[4, i] = x[4] - p[P_WO] * p[P_JN] * x[0]
    rec[5, i] = T_L
    rec[6, i] = x[2]
    rec[7, i] = T


@njit(**_cache)
def simulate_one(p, rec):
    """Run one scenario; fills rec (N_REC x (n_steps+1)); returns the divergence time or inf."""
    n_steps = int(p[P_NSTEP])
    t_end, t_d, Ts = p[P_TEND], p[P_TD], p[P_TS]
    h = t_end / n_steps
    ref, dist = p[P_REF], p[P_DIST]
    A4 = np.zeros((5, 5, 5))          # four mode matrices + the current one
    Phi4 = np.empty((4, N_LEVELS, 5, 5))
    Gam4 = np.empty((4, N_LEVELS, 5, 5))
    J4 = np.zeros(4, dtype=np.int64)
    tables = np.zeros(4, dtype=np.int64)
    c, x1, xm, y, z = np.zeros(5), np.zeros(5), np.zeros(5), np.zeros(5), np.zeros(5)
    f0, d0, f1, d1, fm, dm = (np.zeros(4), np.zeros(4), np.zeros(4), np.zeros(4), np.zeros(4),
                              np.zeros(4))
    key = np.full(4, np.nan)
    x = np.zeros(5)
    held = 1 if Ts > 0.0 else 0
    T_L = dist if t_d <= 0.0 else 0.0
    load_done = t_d <= 0.0
    mode = np.zeros(3, dtype=np.int64)
    mode[0] = 0 if p[P_BL] > 0.0 else 1
    mode[2] = held
    T_hold = 0.0
    next_sample = np.inf
    wo, Jn, a, b, Kp, KI, lim = p[P_WO], p[P_JN], p[P_A], p[P_B], p[P_KP], p[P_KI], p[P_LIM]
    ez = math.exp(-wo * Ts) if held else 0.0
    if held:
        next_sample = 0.0
    else:
        mode[1] = _initial_sat(p, x, ref)
    scale = 1e8 * (1.0 + abs(ref) + abs(dist))
    diverged = np.inf
    t = 0.0
    if held:  # first sample at t = 0
        T = _tcmd(p, x, ref)
        T_hold = min(max(T, -lim), lim)
        next_sample = Ts
    _record(p, x, mode, ref, T_L, T_hold, rec, 0)
    for k in range(n_steps):
        t_grid = (k + 1) * h
        while t < t_grid:
            t_next = t_grid
            event = 0
            if not load_done and t_d <= t_next:
                t_next, event = t_d, 1
            if held and next_sample <= t_next:
                if next_sample < t_next or event == 0:
                    t_next, event = next_sample, 2
                else:
                    event = 3
            if t_next > t:
                _advance(p, x, t_next - t, ref, T_L, T_hold, mode, tables, A4, Phi4, Gam4, J4,
                         h, c, key, x1, xm, y, z, f0, d0, f1, d1, fm, dm)
            t = t_next
            if event == 1 or event == 3:
                T_L = dist
                load_done = True
            if event == 2 or event == 3:
                e = ref - x[0]
                T = _tcmd(p, x, ref)
                Th = min(max(T, -lim), lim)
                x[3] += Ts * e
                if p[P_AW] > 0.0:
                    x[3] += Ts * (Th - T) / (a * Kp)
                x[4] = ez * x[4] + (1.0 - ez) * (Th + wo * Jn * x[0])
                T_hold = Th
                next_sample += Ts
        ok = True
        for i in range(5):
            if not (abs(x[i]) < scale):
                ok = False
        if not ok:
            diverged = t
            for j in range(k + 1, n_steps + 1):
                for ch in range(N_REC):
                    rec[ch, j] = np.nan
            break
        _record(p, x, mode, ref, T_L, T_hold, rec, k + 1)
    return diverged


@njit(**_cache)
def metrics(t, w_L, w_M, T_M, ref, dist, t_d, lim, diverged, out):
    """Metrics from sampled signals (see :func:`twomass.simulate.compute_metrics`)."""
    n = t.size
    t_end = t[n - 1]
    err_ref = 0.02 * abs(ref)
    overshoot = 0.0
    settle = 0.0
    sgn = 1.0 if ref >= 0 else -1.0
    last_out = -1.0
    pre_end = n
    for i in range(n):
        if t[i] >= t_d:
            pre_end = i
            break
    if ref != 0.0:
        for i in range(pre_end):
            ov = sgn * (w_L[i] - ref) / abs(ref)
            if ov > overshoot:
                overshoot = ov
            if abs(w_L[i] - ref) > err_ref:
                last_out = i
        if last_out < 0:
            settle = 0.0
        elif last_out >= pre_end - 1:
            settle = np.inf
        else:
            settle = t[int(last_out) + 1]
    # load step
    dip = 0.0
    recovery = 0.0
    if dist != 0.0 and pre_end < n:
        i0 = max(pre_end - 1, 0)
        base = w_L[pre_end] if t[pre_end] == t_d else w_L[i0]
        sd = 1.0 if dist > 0 else -1.0
        for i in range(pre_end, n):
            dd = sd * (base - w_L[i])
            if dd > dip:
                dip = dd
        band = err_ref if ref != 0.0 else 0.02 * dip
        last = -1
        for i in range(pre_end, n):
            if abs(w_L[i] - ref) > band:
                last = i
        if dip == 0.0 or last < 0:
            recovery = 0.0
        elif last >= n - 1:
            recovery = np.inf
        else:
            recovery = t[last + 1] - t_d
    peak = 0.0
    sat_time = 0.0
    iae = 0.0
    for i in range(n):
        if abs(T_M[i]) > peak:
            peak = abs(T_M[i])
    for i in range(n - 1):
        dt = t[i + 1] - t[i]
        iae += 0.5 * dt * (abs(ref - w_L[i]) + abs(ref - w_L[i + 1]))
        if lim < np.inf:
            s0 = 1.0 if abs(T_M[i]) >= lim * (1 - 1e-12) else 0.0
            s1 = 1.0 if abs(T_M[i + 1]) >= lim * (1 - 1e-12) else 0.0
            sat_time += 0.5 * dt * (s0 + s1)
    # stability: divergence, sustained oscillation or drift in the tail
    stable = 1.0
    if diverged < np.inf or not np.isfinite(iae):
        stable = 0.0
    else:
        scale = 0.0
        for i in range(n):
            v = abs(ref - w_L[i])
            if v > scale:
                scale = v
        if scale > 0.0:
            t_start = max(t_d, 0.0) if t_d < t_end else 0.0
            W = min(0.1 * t_end, 0.5 * (t_end - t_start))
            if W <= 0.0:
                W = 0.1 * t_end
            a2max, a2min, a1max, a1min = -np.inf, np.inf, -np.inf, np.inf
            b2max, b2min, b1max, b1min = -np.inf, np.inf, -np.inf, np.inf
            mean_err, cnt = 0.0, 0
            for i in range(n):
                if t[i] >= t_end - W:
                    a2max, a2min = max(a2max, w_M[i]), min(a2min, w_M[i])
                    b2max, b2min = max(b2max, w_L[i]), min(b2min, w_L[i])
                    mean_err += w_L[i] - ref
                    cnt += 1
                elif t[i] >= t_end - 2 * W:
                    a1max, a1min = max(a1max, w_M[i]), min(a1min, w_M[i])
                    b1max, b1min = max(b1max, w_L[i]), min(b1min, w_L[i])
            A2 = max(a2max - a2min, b2max - b2min)
            A1 = max(a1max - a1min, b1max - b1min) if a1max > -np.inf else A2
            tol = 1e-3 * scale
            if A2 > tol and A2 >= 0.9 * A1:
                stable = 0.0
            if cnt > 0 and abs(mean_err / cnt) > 0.1 * scale:
                stable = 0.0
    out[0] = overshoot
    out[1] = settle
    out[2] = dip
    out[3] = recovery
    out[4] = peak
    out[5] = sat_time / t_end
    out[6] = iae
    out[7] = stable


@njit(**_cache)
def _run_metrics(p, out):
    n = int(p[P_NSTEP]) + 1
    rec = np.empty((N_REC, n))
    div = simulate_one(p, rec)
    t = np.linspace(0.0, p[P_TEND], n)
    metrics(t, rec[1], rec[0], rec[2], p[P_REF], p[P_DIST], p[P_TD], p[P_LIM], div, out)


@njit(cache=True, parallel=True)
def batch_metrics(P, out):
    """Metrics of every row of P (n x N_PARAMS) into out (n x N_METRICS)."""
    for i in prange(P.shape[0]):
        _run_metrics(P[i], out[i])
