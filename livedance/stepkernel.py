"""The compiled step of ``livedance.faststep``: one function numba compiles, frame loop inside.

Kept apart so that numba is imported only by those who step a model. ``cache=True``: the machine
code is stored on disk (``__pycache__`` here, or numba's user cache when that is read-only), so
only the first use after an install or an edit compiles (a few seconds). ``fastmath`` lets the
compiler reorder float sums (float rounding only, as BLAS does) and vectorise ``exp``.
"""

from __future__ import annotations

import numba
import numpy as np

_jit = numba.njit(cache=True, fastmath=True, nogil=True)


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
    xe = np.empty(F + P, np.float32)
    xd = np.empty(H + P if pose_to_decoder else H, np.float32)
    keys = np.empty((L, H), np.float32)
    s = np.empty(L, np.float32)
    a = np.empty(L, np.float32)
    yr = np.empty(head_b.shape[0], np.float32)
    for t in range(T):
        xe[:F] = frames[t]
        xe[F:] = prev
        _stack(xe, e0x, e0h, erx, erh, eb, ehs, ecs, z)
        e = ehs[ehs.shape[0] - 1]
        if arch == 0:  # lstm: the encoder state is the context
            xd[:H] = e
        else:
            i = pos[0]
            window[i] = e
            pos[0] = (i + 1) % L
            # The two attentions below are the same softmax-weighted sum written out twice: a
            # shared helper taking array views ran the whole frame 1.5x slower (numba cannot
            # vectorise over views of unknown layout), and changed the float rounding.
            if arch == 2:  # lstm-sa: keys = window + self-attention(window)
                qkv[i] = qkv_b
                _addmv(e, qkv_w, qkv[i])
                for row in range(L):
                    mx = np.float32(-np.inf)
                    for col in range(L):
                        v = np.float32(0.0)
                        for j in range(H):
                            v += qkv[row, j] * qkv[col, H + j]
                        s[col] = v
                        mx = max(mx, v)
                    tot = np.float32(0.0)
                    for col in range(L):
                        s[col] = np.exp(s[col] - mx)
                        tot += s[col]
                    for j in range(H):
                        keys[row, j] = window[row, j]
                    for col in range(L):
                        wgt = s[col] / tot
                        for j in range(H):
                            keys[row, j] += wgt * qkv[col, 2 * H + j]
            else:  # am: attention straight over the encoder states
                keys[:] = window
            mx = np.float32(-np.inf)
            for row in range(L):
                v = np.float32(0.0)
                for j in range(H):
                    v += keys[row, j] * r[j]
                a[row] = v
                mx = max(mx, v)
            tot = np.float32(0.0)
            for row in range(L):
                a[row] = np.exp(a[row] - mx)
                tot += a[row]
            xd[:H] = 0.0
            for row in range(L):
                wgt = a[row] / tot
                for j in range(H):
                    xd[j] += wgt * keys[row, j]
        if pose_to_decoder:
            xd[H:] = prev
        _stack(xd, d0x, d0h, drx, drh, db, dhs, dcs, z)
        yr[:] = head_b
        _addmv(dhs[dhs.shape[0] - 1], head_w, yr)
        if residual:
            for j in range(P):
                prev[j] += yr[j]
        else:
            prev[:] = yr[:P]
        r[:] = yr[P:]
        out[t] = prev
