"""The compiled step of ``livedance.faststep``: one function numba compiles, frame loop inside.

Kept apart so that numba is imported only by those who step a model. ``cache=True``: the machine
code is stored on disk (``__pycache__`` here, or numba's user cache when that is read-only), so
only the first use after an install or an edit compiles (a few seconds). ``fastmath`` lets the
compiler reorder float sums (float rounding only, as BLAS does) and vectorise ``exp``.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from livedance.model.sampling import CONTEXT_EPS, LOG_SIGMA_MAX, LOG_SIGMA_MIN

_LS_MIN, _LS_MAX = LOG_SIGMA_MIN, LOG_SIGMA_MAX
_EPS = CONTEXT_EPS
_jit = numba.njit(cache=True, fastmath=True, nogil=True)
_jit_inlined = numba.njit(cache=True, fastmath=True, nogil=True, inline="always")


@_jit
def _addmv(x, w, z):
    """z += x @ w for x (n,), w (n, m) row-major: four rows per pass over z."""
    n, m = w.shape
    i = 0
    while i + 4 <= n:
        a0, a1, a2, a3 = x[i], x[i + 1], x[i + 2], x[i + 3]
        for j in range(m):
            z[j] += a0 * w[i, j] + a1 * w[i + 1, j] + a2 * w[i + 2, j] + a3 * w[i + 3, j]
        i += 4
    while i < n:
        a0 = x[i]
        for j in range(m):
            z[j] += a0 * w[i, j]
        i += 1


@_jit
def _cell(x, wx, wh, b, h, c, z):
    """One LSTM layer in place: gates (i, f, o | g) = b + x @ wx + h @ wh; updates h and c."""
    H = h.shape[0]
    one, two = np.float32(1.0), np.float32(2.0)
    z[:] = b
    _addmv(x, wx, z)
    _addmv(h, wh, z)
    for j in range(H):
        ig = one / (one + np.exp(-z[j]))
        fg = one / (one + np.exp(-z[H + j]))
        og = one / (one + np.exp(-z[2 * H + j]))
        g = one - two / (one + np.exp(two * z[3 * H + j]))  # tanh
        cj = fg * c[j] + ig * g
        c[j] = cj
        h[j] = og * (one - two / (one + np.exp(two * cj)))


@_jit
def _stack(x, w0x, w0h, wrx, wrh, b, hs, cs, z):
    """Stacked layers: layer 0 reads x, layer k reads layer k-1's new h."""
    _cell(x, w0x, w0h, b[0], hs[0], cs[0], z)
    for k in range(1, hs.shape[0]):
        _cell(hs[k - 1], wrx[k - 1], wrh[k - 1], b[k], hs[k], cs[k], z)


@_jit_inlined  # inlined into run_frames: as a call it cost the frame 28%
def _attend(q, kv, k_at, v_at, H, s, out):
    """out[:H] += softmax_l(q[:H] . kv[l, k_at:k_at+H]) weighted sum of kv[l, v_at:v_at+H].

    One query over the L rows of ``kv``, which holds the keys and the values side by side at
    column offsets ``k_at`` and ``v_at``; ``s`` (L,) is scratch. Whole arrays and offsets rather
    than column views, so that numba keeps them contiguous and vectorises the sums.
    """
    L = kv.shape[0]
    mx = np.float32(-np.inf)
    for row in range(L):
        acc = np.float32(0.0)
        for j in range(H):
            acc += q[j] * kv[row, k_at + j]
        s[row] = acc
        mx = max(mx, acc)
    tot = np.float32(0.0)
    for row in range(L):
        s[row] = np.exp(s[row] - mx)
        tot += s[row]
    for row in range(L):
        w = s[row] / tot
        for j in range(H):
            out[j] += w * kv[row, v_at + j]


_GOLDEN = np.uint64(0x9E3779B97F4A7C15)
_M1 = np.uint64(0xBF58476D1CE4E5B9)
_M2 = np.uint64(0x94D049BB133111EB)


@_jit
def _uniform(key, n):
    """Uniform number ``n`` of stream ``key``: splitmix64, as ``sampling.uniforms``."""
    z = key + np.uint64(n) * _GOLDEN
    z = (z ^ (z >> np.uint64(30))) * _M1
    z = (z ^ (z >> np.uint64(27))) * _M2
    z = z ^ (z >> np.uint64(31))
    return (np.float64(z >> np.uint64(11)) + 0.5) * (1.0 / 9007199254740992.0)


@_jit
def _normals(key, frame, P, zs, rho, n_first):
    """The first ``n_first`` of the P + 1 normals of frame ``frame`` into ``zs``, smoothed across
    frames (AR(1)); the others are left as they are (a piece head needs only the first)."""
    base = frame * (2 + 2 * P)
    c = np.sqrt(1.0 - rho * rho)
    for j in range(n_first):
        u1 = _uniform(key, base + 2 * j)
        u2 = _uniform(key, base + 2 * j + 1)
        n = np.sqrt(-2.0 * np.log(u1)) * np.cos(2.0 * np.pi * u2)
        zs[j] = n if frame == 0 else rho * zs[j] + c * n


@_jit
def _categorical(yr, K, k, temperature, u):
    """The index drawn from the logits ``yr[:K]`` (``k`` the largest) at ``temperature`` by the
    uniform ``u``: the inverse CDF, summed in float64 in order (``pieces.draw_piece``)."""
    mx = np.float64(yr[k])
    tot = 0.0
    for i in range(K):
        tot += np.exp((np.float64(yr[i]) - mx) / temperature)
    acc = 0.0
    for i in range(K):
        acc += np.exp((np.float64(yr[i]) - mx) / temperature) / tot
        if acc > u:
            return i
    return K - 1


@_jit
def _sample(yr, K, P, temperature, key, frame, prev, change, zs, rho):
    """prev = a draw of the mixture in ``yr`` (logits, means, log stds), in place; with
    ``change`` the means are changes from ``prev``.

    The fresh normals of frame ``frame`` come from uniforms ``frame * (2 + 2P) ...`` of the
    stream, two each (the component's first); ``zs`` (P + 1,) holds them smoothed across frames
    (AR(1) with ``rho``), as ``sampling.Draws`` does.
    """
    _normals(key, frame, P, zs, rho, P + 1)
    k = 0
    for i in range(1, K):
        if yr[i] > yr[k]:
            k = i
    if not change:
        prev[:] = 0.0
    if temperature <= 0.0:
        mu0 = K + k * P
        for j in range(P):
            prev[j] += yr[mu0 + j]
        return
    u = 0.5 * (1.0 + math.erf(zs[0] / np.sqrt(2.0)))
    k = _categorical(yr, K, k, temperature, u)
    mu0 = K + k * P
    ls0 = K + K * P + k * P
    t32 = np.float32(temperature)
    for j in range(P):
        z = np.float32(zs[1 + j])
        ls = min(max(yr[ls0 + j], np.float32(_LS_MIN)), np.float32(_LS_MAX))
        prev[j] = prev[j] + yr[mu0 + j] + t32 * np.exp(ls) * z


@_jit_inlined
def _phase_cost(pphase, row, last):
    """The phase prior's cost of codebook ``row`` after row ``last`` (``pieces.phase_costs``):
    1 - cos of how far ``row`` starts in its dance's bar from where ``last`` ended."""
    return np.float32(1.0) - (pphase[row, 0] * pphase[last, 2] + pphase[row, 1] * pphase[last, 3])


@_jit
def _play(yr, Q, M, book, pfade, pjoin, pst, poff, pvel, wv, temperature, match, u, prev, pphase,
          wm):  # fmt: skip
    """prev = the next frame of the piece being danced, as ``DanceModel._play``: at a piece's
    start one is drawn from the logits ``yr[:Q]`` with the uniform ``u`` (``pieces.draw_piece``)
    and the join offset ``poff`` from ``prev`` is set (on the channels ``pjoin`` keeps); with
    ``match`` the logits are lowered by the continuity prior first; of the ``M`` members of the
    drawn cluster the one that starts nearest ``prev`` is danced (and with ``wv`` > 0 whose first
    change is nearest the last change ``pvel``, kept here; with ``wm`` > 0 that goes on in the
    bar, ``wm`` times the phase prior's cost from the ``pphase`` table); ``pst`` (2,) is
    [codebook row, frame of it]."""
    at = pst[1]
    if at == 0:
        if match > 0.0:  # the continuity prior, as DanceModel._play
            P = prev.shape[0]
            for i in range(Q):
                acc = np.float32(0.0)
                for j in range(P):
                    g = (prev[j] - book[i * M, 0, j]) * pjoin[j]
                    acc += g * g
                yr[i] -= np.float32(match) * (acc / np.float32(P))
        k = 0
        for i in range(1, Q):
            if yr[i] > yr[k]:
                k = i
        if temperature > 0.0:
            k = _categorical(yr, Q, k, temperature, u)
        if M > 1:  # the member that starts nearest the pose
            best, row = np.float32(np.inf), k * M
            for m in range(M):
                acc = np.float32(0.0)
                for j in range(prev.shape[0]):
                    g = prev[j] - book[k * M + m, 0, j]
                    c = g * g
                    if wv > 0.0:
                        dv = pvel[j] - (book[k * M + m, 1, j] - book[k * M + m, 0, j])
                        c += np.float32(wv) * dv * dv
                    acc += c * pjoin[j]
                if wm > 0.0 and pst[0] >= 0:
                    acc += np.float32(wm) * _phase_cost(pphase, k * M + m, pst[0])
                if acc < best:
                    best, row = acc, k * M + m
            k = row
        pst[0] = k
        for j in range(prev.shape[0]):
            poff[j] = (prev[j] - book[k, 0, j]) * pjoin[j]
    k = pst[0]
    w = pfade[at]
    for j in range(prev.shape[0]):
        f = book[k, at + 1, j] + poff[j] * w
        pvel[j] = f - prev[j]
        prev[j] = f
    pst[1] = (at + 1) % pfade.shape[0]


@_jit_inlined
def _ring_next(pos, L1):
    """The music context's ring moves on a column: (its newest column, the frames seen), with
    ``pos`` (newest column, frames seen) updated."""
    p = (pos[0] + 1) % L1
    pos[0] = p
    pos[1] += 1
    return p, pos[1]


@_jit
def _context(x, ch, lags, a, mean, var, cov, ring, pos, fmean, out):
    """One frame of the music context into ``out`` (C * lags + F,), as
    ``sampling.ContextState``: lagged autocorrelations, then every feature's average."""
    b = 1.0 - a
    C, NL = cov.shape
    L1 = ring.shape[1]
    p, seen = _ring_next(pos, L1)
    for c in range(C):
        v = np.float64(x[ch[c]])
        mean[c] = a * mean[c] + b * v
        d = v - mean[c]
        ring[c, p] = d
        var[c] = a * var[c] + b * d * d
        for i in range(NL):
            lag = lags[i]
            past = ring[c, (p - lag) % L1] if lag < seen else 0.0
            cov[c, i] = a * cov[c, i] + b * d * past
            out[c * NL + i] = np.float32(cov[c, i] / (var[c] + _EPS))
    for f in range(fmean.shape[0]):
        fmean[f] = a * fmean[f] + b * np.float64(x[f])
        out[C * NL + f] = np.float32(fmean[f])


@_jit
def _context_window(x, ch, lags, W, s1, s2, sl, ring, pos, fring, fs, fsq, out):
    """One frame of the music context over the last ``W`` frames into ``out`` (C * lags + F
    [+ F],), as ``sampling.ContextState`` with a window: running sums of the values, their
    squares and lagged products (and of every feature, and its square), the frame ``W`` back
    leaving them; then the lagged autocorrelations, every feature's mean [and spread]."""
    C, NL = sl.shape
    L1 = ring.shape[1]
    p, seen = _ring_next(pos, L1)
    full = seen > W
    q = (p - W) % L1  # the frame that leaves
    n = np.float64(min(seen, W))
    for c in range(C):
        v = np.float64(x[ch[c]])
        ring[c, p] = v
        old = ring[c, q]
        s1[c] = s1[c] + v
        s2[c] = s2[c] + v * v
        for i in range(NL):
            lag = lags[i]
            if lag < seen:
                sl[c, i] = sl[c, i] + v * ring[c, (p - lag) % L1]
        if full:
            s1[c] = s1[c] - old
            s2[c] = s2[c] - old * old
            for i in range(NL):
                sl[c, i] = sl[c, i] - ring[c, (p - W + lags[i]) % L1] * old
        m = s1[c] / n
        var = s2[c] / n - m * m
        for i in range(NL):
            lag = lags[i]
            ac = 0.0
            if lag < n:
                ac = (sl[c, i] / max(n - lag, 1.0) - m * m) / (var + _EPS)
            out[c * NL + i] = np.float32(ac)
    NF = fs.shape[0]
    for f in range(NF):
        v = np.float64(x[f])
        fring[f, p] = v
        fs[f] = fs[f] + v
        if fsq.shape[0] > 0:
            fsq[f] = fsq[f] + v * v
        if full:
            gone = fring[f, q]
            fs[f] = fs[f] - gone
            if fsq.shape[0] > 0:
                fsq[f] = fsq[f] - gone * gone
        fm = fs[f] / n
        out[C * NL + f] = np.float32(fm)
        if fsq.shape[0] > 0:
            out[C * NL + NF + f] = np.float32(math.sqrt(max(fsq[f] / n - fm * fm, 0.0)))


@_jit
def _genre(ctx, gw, gb, gm, gs, out):
    """The fixed genre estimator: softmax(((ctx - gm) / gs) @ gw + gb) into ``out`` (G,)."""
    G = gb.shape[0]
    mx = np.float32(-np.inf)
    for g in range(G):
        acc = gb[g]
        for i in range(ctx.shape[0]):
            acc += (ctx[i] - gm[i]) / gs[i] * gw[i, g]
        out[g] = acc
        mx = max(mx, acc)
    tot = np.float32(0.0)
    for g in range(G):
        out[g] = np.exp(out[g] - mx)
        tot += out[g]
    for g in range(G):
        out[g] /= tot


@_jit_inlined
def _reading_mass(gavg, n):
    """The mass of the steady genre reading ``gavg[:n]``, clamped to 0..1 (how far it has
    filled since a fresh stream), as ``DanceModel._reading_mass``."""
    mass = np.float32(0.0)
    for g in range(n):
        mass += gavg[g]
    return min(max(mass, np.float32(0.0)), np.float32(1.0))


@_jit_inlined
def _first_max(v, n):
    """The index of the largest of ``v[:n]`` (the first of equals)."""
    best = 0
    for g in range(1, n):
        if v[g] > v[best]:
            best = g
    return best


@_jit
def _nearest_song(ctx, gm, gs, song_ctx):
    """The row of ``song_ctx`` (S, C) nearest the context normalised as the genre estimator's
    input, ``(ctx - gm) / gs``, in squared distance (the first of equals)."""
    best, near = np.float32(np.inf), 0
    for k in range(song_ctx.shape[0]):
        acc = np.float32(0.0)
        for i in range(ctx.shape[0]):
            d = (ctx[i] - gm[i]) / gs[i] - song_ctx[k, i]
            acc += d * d
        if acc < best:
            best, near = acc, k
    return near


@_jit
def run_frames(
    frames,
    out,
    arch,
    residual,
    pose_to_decoder,
    ew,
    eb,
    ehs,
    ecs,
    dw,
    db,
    dhs,
    dcs,
    head_w,
    head_b,
    qkv_w,
    qkv_b,
    window,
    qkv,
    r,
    prev,
    pos,
    K,
    temp,
    rng,
    zs,
    rho,
    feed_noise,
    ctx_ch,
    ctx_lags,
    ctx_a,
    ctx_mean,
    ctx_var,
    ctx_cov,
    ctx_ring,
    ctx_pos,
    ctx_fmean,
    ctx_window,
    ctx_fring,
    ctx_fsq,
    gw,
    gb,
    gm,
    gs,
    book,
    pfade,
    pjoin,
    members,
    pst,
    poff,
    pvel,
    piece_vel_w,
    piece_temp,
    piece_match,
    pgenre,
    piece_genre_w,
    piece_genre_w0,
    piece_genre_k,
    hold_w,
    lean_target,
    lean_a,
    glean,
    psong,
    song_ctx,
    piece_song_w,
    pspeed,
    pweights,
    pace_ref,
    piece_pace_w,
    pace_band,
    pace_a,
    pace,
    ptarget,
    pgenre_a,
    gavg,
    pnext,
    piece_next_w,
    next_release,
    pphase,
    piece_phase_w,
    piece_phase_m,
    pgenres,
):
    """Steps ``frames`` (T, F) through the network, poses into ``out`` (T, P); state in place.

    ``ew`` / ``dw``: (layer-0 input rows, layer-0 recurrent rows, deeper input rows, deeper
    recurrent rows) of the encoder / decoder; ``r`` is the decoder attention's query over the
    keys, computed with the last output; ``pos`` (1,) the next ring row.
    """
    T, F = frames.shape
    P = prev.shape[0]
    H = ehs.shape[1]
    L = window.shape[0]
    e0x, e0h, erx, erh = ew
    d0x, d0h, drx, drh = dw
    z = np.empty(4 * H, np.float32)
    NC = ctx_cov.shape[0] * ctx_cov.shape[1] + ctx_fmean.shape[0] + ctx_fsq.shape[0]
    NC = NC if ctx_lags.shape[0] > 0 else 0
    G = gb.shape[0]
    xe = np.empty(F + NC + G + P, np.float32)
    ctx = np.empty(NC, np.float32)
    gp = np.empty(G, np.float32)
    Q = book.shape[0] // members  # a piece head: its logits, then the codebook's pieces are danced
    n_head = K * (1 + 2 * P) if K > 0 else (Q if Q > 0 else P)
    xd = np.empty(d0x.shape[0], np.float32)  # attention context [, pose] [, genre]
    n_dp = H + P if pose_to_decoder else H
    keys = np.empty((L, H), np.float32)
    s = np.empty(L, np.float32)
    yr = np.empty(head_b.shape[0], np.float32)
    for t in range(T):
        xe[:F] = frames[t]
        if NC > 0 and ctx_window > 0:
            _context_window(frames[t], ctx_ch, ctx_lags, ctx_window, ctx_mean, ctx_var, ctx_cov,
                            ctx_ring, ctx_pos, ctx_fring, ctx_fmean, ctx_fsq, ctx)  # fmt: skip
            xe[F : F + NC] = ctx
        elif NC > 0:
            _context(frames[t], ctx_ch, ctx_lags, ctx_a, ctx_mean, ctx_var, ctx_cov, ctx_ring,
                     ctx_pos, ctx_fmean, ctx)  # fmt: skip
            xe[F : F + NC] = ctx
        if G > 0:
            _genre(ctx, gw, gb, gm, gs, gp)
            xe[F + NC : F + NC + G] = gp
        xe[F + NC + G :] = prev
        _stack(xe, e0x, e0h, erx, erh, eb, ehs, ecs, z)
        e = ehs[ehs.shape[0] - 1]
        if arch == 0:  # lstm: the encoder state is the context
            xd[:H] = e
        else:
            i = pos[0]
            window[i] = e
            pos[0] = (i + 1) % L
            if arch == 2:  # lstm-sa: keys = window + self-attention(window)
                qkv[i] = qkv_b
                _addmv(e, qkv_w, qkv[i])
                for row in range(L):
                    keys[row] = window[row]
                    _attend(qkv[row], qkv, H, 2 * H, H, s, keys[row])
            else:  # am: attention straight over the encoder states
                keys[:] = window
            xd[:H] = 0.0
            _attend(r, keys, 0, 0, H, s, xd)
        if pose_to_decoder:
            xd[H:n_dp] = prev
        if xd.shape[0] > n_dp:  # the decoder reads the genre probabilities (genre_to_decoder)
            xd[n_dp:] = gp
        _stack(xd, d0x, d0h, drx, drh, db, dhs, dcs, z)
        yr[:] = head_b
        _addmv(dhs[dhs.shape[0] - 1], head_w, yr)
        if K > 0:
            _sample(yr, K, P, np.float64(temp[0]), rng[0], np.int64(rng[1]), prev, residual,
                    zs, rho)  # fmt: skip
            rng[1] += np.uint64(1)
        elif Q > 0:
            _normals(rng[0], np.int64(rng[1]), P, zs, rho, 1)  # the draw's normal only
            rng[1] += np.uint64(1)
            u = 0.5 * (1.0 + math.erf(zs[0] / np.sqrt(2.0)))
            tp = np.float64(temp[0]) * piece_temp
            if ptarget.shape[0] > 0:  # the steady genre reading of the pace prior, every frame
                ga = np.float32(pgenre_a)
                for g in range(G):
                    gavg[g] = ga * gavg[g] + (np.float32(1.0) - ga) * gp[g]
            if piece_genre_w > 0.0 and pst[1] == 0:  # the genre prior, as DanceModel.step
                named = _first_max(gp, G)  # the genre the music estimator names
                wg = np.float32(piece_genre_w)
                if piece_genre_k > 0.0:  # the ramp: from piece_genre_w0 as the reading fills
                    mass = _reading_mass(gavg, G)
                    gw0 = np.float32(piece_genre_w0)
                    wg = np.float32(
                        gw0 + (wg - gw0) * np.float32(mass ** np.float32(piece_genre_k))
                    )
                for i in range(Q):
                    yr[i] += pgenre[i, named] * wg
                if hold_w > 0.0 and pst[0] >= 0:  # the genre hold: more, the further it drifted
                    short = max(lean_target[named] - glean[named], np.float32(0.0))
                    wl = short * np.float32(hold_w)
                    for i in range(Q):
                        yr[i] += pgenre[i, named] * wl
            if piece_song_w > 0.0 and pst[1] == 0:  # the song prior, as DanceModel.step
                near = _nearest_song(ctx, gm, gs, song_ctx)
                ws = np.float32(piece_song_w)
                for i in range(Q):
                    yr[i] += psong[i, near] * ws
            if piece_pace_w > 0.0 and pst[1] == 0:  # the pace prior, as DanceModel.step
                ref = pace_ref[0]
                if ptarget.shape[0] > 0:  # the reference of the genre the reading names most
                    ref = ptarget[_first_max(gavg, G)]
                lr = np.float32(np.log(pace[0] / ref))
                over = max(abs(lr) - np.float32(pace_band), np.float32(0.0))
                wo = np.float32(piece_pace_w) * (over if lr > 0 else -over)
                for i in range(Q):
                    yr[i] += -wo * pspeed[i]
            if piece_next_w > 0.0 and pst[1] == 0 and pst[0] >= 0:  # the transition prior
                wn = np.float32(piece_next_w)
                cur = pst[0] // members
                if next_release > 0.0:  # off for a piece of another genre than the one heard
                    named = _first_max(gp, G)
                    if (
                        _reading_mass(gavg, G) >= np.float32(next_release)
                        and _first_max(pgenre[cur], G) != named
                        and _first_max(gavg, G) == named
                    ):
                        wn = np.float32(0.0)
                for i in range(Q):
                    yr[i] += pnext[cur, i] * wn
            wm = np.float32(0.0)  # the phase prior, while the reading names a genre with a bar
            if (
                piece_phase_w > 0.0
                and pst[1] == 0
                and pst[0] >= 0
                and pgenres[_first_max(gavg, G)] > 0
            ):
                wm = np.float32(piece_phase_m)
                wp = np.float32(piece_phase_w)
                for i in range(Q):
                    least = _phase_cost(pphase, i * members, pst[0])
                    for m in range(1, members):
                        least = min(least, _phase_cost(pphase, i * members + m, pst[0]))
                    yr[i] -= wp * least
            _play(yr, Q, members, book, pfade, pjoin, pst, poff, pvel, piece_vel_w, tp,
                  piece_match, u, prev, pphase, wm)  # fmt: skip
            if hold_w > 0.0:  # the lean of the pieces danced, with this frame's piece
                cq = pst[0] // members
                la = np.float32(lean_a)
                for g in range(G):
                    glean[g] = la * glean[g] + (np.float32(1.0) - la) * pgenre[cq, g]
            if piece_pace_w > 0.0:  # the average pace, with this frame's change
                moved, step = np.float32(0.0), np.float32(0.0)  # as pieces.pace_speed
                for j in range(P):
                    dv = pvel[j] * pweights[0, j]
                    moved += dv * dv
                    dv = (prev[j] - pweights[2, j]) * pweights[1, j]
                    step += dv * dv
                sq = moved + step
                pa = np.float32(pace_a)
                pace[0] = pa * pace[0] + (np.float32(1.0) - pa) * np.float32(np.sqrt(sq))
        elif residual:
            for j in range(P):
                prev[j] += yr[j]
        else:
            prev[:] = yr[:P]
        r[:] = yr[n_head:]
        out[t] = prev
        if K == 0 and feed_noise > 0.0:  # sampling by noise on the fed-back pose only
            tn = np.float64(temp[0])
            _normals(rng[0], np.int64(rng[1]), P, zs, rho, P + 1)
            rng[1] += np.uint64(1)
            if tn > 0.0:
                a = np.float32(tn * feed_noise)
                for j in range(P):
                    prev[j] += a * np.float32(zs[1 + j])
