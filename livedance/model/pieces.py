"""A codebook of short motion pieces, the categorical head's vocabulary (``ModelConfig.pieces``).

The head of a piece model does not regress the next pose: it gives logits over ``pieces`` real
pieces of the training dances, each ``piece_length`` frames long, and the stream dances the
piece it draws, frame by frame, before it draws the next. A mean of plausible next poses is a
blur; a draw among real pieces is a real move (the argument of MoGlow and Bailando for sampling).

- **The codebook** (``fit_pieces``): windows of ``piece_length + 1`` normalised pose frames
  (the frame before the piece, then the piece) from every training song, clustered by k-means
  (k-means++ start, seeded), and each cluster replaced by the real window nearest its centre (a
  medoid: a centre is an average of windows, so it moves less than any of them).
- **Members** (``piece_members`` > 1): each cluster keeps that many of its real windows, the
  medoid and others whose first frames lie far apart; the head draws a cluster, and the stream
  dances the member that starts nearest its pose, so that the join's offset is small.
- **Labels** (``DanceModel.piece_labels``): the piece of frame t is the cluster of the nearest
  window of the codebook to the truth's frames t-1 .. t+length-1, in the same units; the head learns it by cross-entropy at
  every frame, so a piece can start at any frame, as it does in a stream.
- **Playback** (``DanceModel.step``, with ``draw_piece`` and ``fade``): when a piece is drawn at
  fed-back pose ``prev``, the offset between ``prev`` and the piece's first frame (the frame
  before it) is added to its frames, fading out, so that the dance joins on where it is: linearly
  within the piece (``piece_fade`` 0, ending on the real piece), or exponentially with a time
  constant of ``piece_fade`` frames (a slower drift back to the pieces' postures), without
  offsetting the root's step and turn, which are velocities (``JOIN_FREE``).

Plain numpy here (the reference, used by ``DanceModel.step``); training builds the codebook once
and stores it with the weights (the ``pieces`` buffer).
"""

from __future__ import annotations

import numpy as np

JOIN_FREE: tuple[str, ...] = ("root_dx", "root_dz", "root_dyaw")  # per-frame changes, not places


def join_mask(channels: list[str]) -> np.ndarray:
    """(P,) float32: 1 on the pose channels a join offsets, 0 on the velocities (``JOIN_FREE``)."""
    return np.array([0.0 if c in JOIN_FREE else 1.0 for c in channels], np.float32)


def window_starts(mask: np.ndarray, length: int) -> np.ndarray:
    """(N,) int64: the first frame of every fully known window of ``length + 1`` frames of one
    sequence's ``mask`` (T, P), in order (``piece_windows`` takes these windows)."""
    W = length + 1
    m = np.asarray(mask, bool)
    if len(m) < W:
        return np.zeros(0, np.int64)
    known = m.all(axis=1).astype(np.int64)
    run = np.convolve(known, np.ones(W, np.int64), mode="valid")  # known frames per window
    return np.flatnonzero(run == W).astype(np.int64)


def piece_windows(poses: list[np.ndarray], masks: list[np.ndarray], length: int) -> np.ndarray:
    """Every fully known window of ``length + 1`` frames of every sequence: (N, length + 1, P)."""
    W = length + 1
    out = []
    for p, m in zip(poses, masks):
        p = np.asarray(p, np.float32)
        starts = window_starts(m, length)
        if not len(starts):
            continue
        out.append(p[starts[:, None] + np.arange(W)])
    if not out or not sum(len(o) for o in out):
        raise ValueError(f"no fully known window of {W} frames to build motion pieces from")
    return np.concatenate(out)


def _sq_dist(x: np.ndarray, c: np.ndarray, xx: np.ndarray) -> np.ndarray:
    """Squared distances (N, K) between rows of ``x`` (norms ``xx``) and of ``c``."""
    return xx[:, None] - 2.0 * (x @ c.T) + (c * c).sum(1)[None]


def _cluster_sums(X: np.ndarray, label: np.ndarray, n: np.ndarray) -> np.ndarray:
    """The float64 sum of the rows of ``X`` (N, D) in each cluster with a member (``n`` > 0,
    in cluster order), each added in row order: the floats of ``np.add.at``, bit for bit, in a
    fifth of its time (the shipped codebook's fit: 12 s, 55 s with ``np.add.at``)."""
    return np.stack([X[label == q].sum(0, dtype=np.float64) for q in np.flatnonzero(n)])


def fit_pieces(
    poses: list[np.ndarray],
    masks: list[np.ndarray],
    count: int,
    length: int,
    seed: int = 0,
    iterations: int = 15,
    init_sample: int = 8000,
    members: int = 1,
    return_index: bool = False,
) -> np.ndarray | tuple[np.ndarray, np.ndarray]:
    """The codebook: ``count`` clusters of ``members`` real windows each, (count * members,
    length + 1, P) float32, cluster by cluster; see the module docstring. A cluster's first
    member is its medoid, the others are windows of the cluster chosen farthest apart by their
    first frame (so that a draw finds one that starts near the pose); a cluster of fewer windows
    repeats its medoid. Deterministic for a seed (one BLAS thread gives the same floats). With
    ``return_index``, also (count * members,) int64: each row's window among ``piece_windows``'s
    (``window_sources`` says where it lies)."""
    X3 = piece_windows(poses, masks, length)
    N = len(X3)
    if N < count:
        raise ValueError(f"{N} windows of {length + 1} frames are too few for {count} pieces")
    X = X3.reshape(N, -1)
    xx = (X * X).sum(1)
    rng = np.random.default_rng(seed)
    sub = X[rng.choice(N, size=min(init_sample, N), replace=False)]
    centres = np.empty((count, X.shape[1]), np.float32)
    centres[0] = sub[rng.integers(len(sub))]
    d2 = ((sub - centres[0]) ** 2).sum(1).astype(np.float64)
    for k in range(1, count):  # k-means++ over a sample
        i = (
            int(rng.choice(len(sub), p=d2 / d2.sum()))
            if d2.sum() > 0
            else int(rng.integers(len(sub)))
        )
        centres[k] = sub[i]
        d2 = np.minimum(d2, ((sub - sub[i]) ** 2).sum(1))
    for _ in range(iterations):  # Lloyd
        label = _sq_dist(X, centres, xx).argmin(1)
        n = np.bincount(label, minlength=count)
        filled = n > 0
        centres[filled] = (_cluster_sums(X, label, n) / n[filled, None]).astype(np.float32)
    d = _sq_dist(X, centres, xx)
    medoid = d.argmin(0)  # the real window nearest each centre
    label = d.argmin(1)
    chosen = []
    for q in range(count):  # farthest-point sampling of first frames, from the medoid
        inside = np.flatnonzero(label == q)
        first = X3[inside, 0]  # (n, P)
        near = ((first - X3[medoid[q], 0]) ** 2).sum(1)  # to the nearest member chosen
        pick = [int(medoid[q])]
        while len(pick) < members:
            if not len(near) or near.max() <= 0:  # no window left apart: the medoid again
                pick.append(int(medoid[q]))
                continue
            i = int(near.argmax())
            pick.append(int(inside[i]))
            near = np.minimum(near, ((first - first[i]) ** 2).sum(1))
        chosen.extend(pick)
    book = np.ascontiguousarray(X3[np.array(chosen)], dtype=np.float32)
    return (book, np.array(chosen, np.int64)) if return_index else book


def window_sources(masks: list[np.ndarray], length: int) -> np.ndarray:
    """(N, 2) int64: the sequence and first frame of each window of ``piece_windows`` (the same
    order)."""
    out = [np.zeros((0, 2), np.int64)]
    for i, m in enumerate(masks):
        starts = window_starts(m, length)
        out.append(np.stack([np.full(len(starts), i, np.int64), starts], axis=1))
    return np.concatenate(out)


WALTZ_BAR = (20.0, 40.0)  # per minute: where a waltz's bar is looked for (the data's: 29-30)
ANY_REPEAT = (10.0, 70.0)  # per minute: where the other dances' strongest repeat is looked for
PHASE_WIDTH = 0.15  # the phase filter's Gaussian width, a share of the repeat's frequency


def peak_per_minute(x: np.ndarray, fps: float, low: float, high: float, pad: int = 32) -> float:
    """The frequency, per minute, of the strongest peak of the spectrum of ``x`` (a signal at
    ``fps``, its mean taken off, Hann-windowed, zero-padded ``pad`` times for a fine grid) within
    ``low`` .. ``high`` per minute: how often a dance's speed repeats (a waltz's bar: 29-30)."""
    x = np.asarray(x, dtype=np.float64)
    if len(x) < 2 or not 0 <= low < high:
        raise ValueError(
            f"need two samples or more and 0 <= low < high, not {len(x)}, {low}, {high}"
        )
    n = len(x) * pad
    spec = np.abs(np.fft.rfft((x - x.mean()) * np.hanning(len(x)), n))
    f = np.fft.rfftfreq(n, 1.0 / fps) * 60.0
    inside = (f > low) & (f < high)
    if not inside.any():
        raise ValueError(f"no frequency within {low}..{high} per minute at {fps} fps")
    return float(f[inside][np.argmax(spec[inside])])


def repeat_phase(x: np.ndarray, fps: float, band: tuple[float, float]) -> np.ndarray:
    """(T,) float64 radians: the phase of a signal (a dance's speed) about its strongest repeat
    in ``band`` (per minute): its spectrum through a Gaussian of ``PHASE_WIDTH`` of that
    frequency, positive frequencies only (the analytic signal of that band)."""
    x = np.asarray(x, dtype=np.float64)
    f0 = peak_per_minute(x, fps, *band) / 60.0
    spec = np.fft.fft(x - x.mean())
    f = np.fft.fftfreq(len(x), 1.0 / fps)
    gain = 2.0 * np.exp(-0.5 * ((f - f0) / (PHASE_WIDTH * f0)) ** 2) * (f > 0)
    return np.angle(np.fft.ifft(spec * gain))


def piece_phases(
    index: np.ndarray, poses: list[np.ndarray], masks: list[np.ndarray], waltz: list[bool],
    weights: np.ndarray, fps: float, length: int,
) -> np.ndarray:  # fmt: skip
    """(rows, 4) float32: where in its dance's bar each codebook row starts and ends, as unit
    vectors (cos and sin of the phase at the row's first frame, then at its last), for the phase
    prior (``ModelConfig.piece_phase``). ``index`` is ``fit_pieces``'s (each row's window); the
    phase is ``repeat_phase`` of the dance's pace (``pace_speed`` of the normalised ``poses``,
    frames not fully known at the dance's mean) about its bar (``WALTZ_BAR``) for a waltz
    (``waltz[i]``), about its strongest repeat otherwise (``ANY_REPEAT``). Giving only the
    waltzes' rows a phase (no cost from or to the others) kept the tempo less and switched less
    (models/README.md "The dance's tempo")."""
    src = window_sources(masks, length)[np.asarray(index, np.int64)]
    phases = []
    for p, m, w in zip(poses, masks, waltz):
        p = np.asarray(p, np.float32)
        known = np.asarray(m, bool).all(axis=1)
        both = np.r_[False, known[1:] & known[:-1]]
        pace = np.zeros(len(p), np.float64)
        pace[1:] = pace_speed(np.diff(p, axis=0), p[1:], weights)
        pace[~both] = pace[both].mean() if both.any() else 0.0
        phases.append(repeat_phase(pace, fps, WALTZ_BAR if w else ANY_REPEAT))
    start = np.array([phases[i][t] for i, t in src])
    end = np.array([phases[i][t + length] for i, t in src])
    return np.stack([np.cos(start), np.sin(start), np.cos(end), np.sin(end)], 1).astype(np.float32)


def phase_costs(table: np.ndarray, last: int) -> np.ndarray:
    """(rows,) float32: the phase prior's cost of each row after row ``last`` (``piece_phases``'s
    ``table``): 1 - cos of how far the row starts in its dance's bar from where ``last`` ended (in
    the compiled step's order of sums)."""
    t = np.asarray(table, np.float32)
    return np.float32(1.0) - (t[:, 0] * t[last, 2] + t[:, 1] * t[last, 3])


def draw_piece(logits: np.ndarray, temperature: float, u: float) -> int:
    """The piece drawn from ``logits`` (Q,) at ``temperature`` with the uniform ``u`` (inverse
    CDF, in float64 as the compiled step); temperature 0: the likeliest piece."""
    k = int(np.argmax(logits))
    if temperature <= 0:
        return k
    w = np.exp((logits.astype(np.float64) - float(logits[k])) / temperature)
    cdf = np.cumsum(w / np.cumsum(w)[-1])  # sums in order, as the compiled step adds them
    hit = np.flatnonzero(cdf > u)
    return int(hit[0]) if len(hit) else len(logits) - 1


def fade(length: int, tau: float = 0.0) -> np.ndarray:
    """How much of the join offset is left at each frame k of a piece, (length,) float32: with
    ``tau`` 0, 1 - (k+1)/length (gone at the piece's last frame); else exp(-(k+1)/tau) (the rest
    of it is in the pose the next piece joins on from)."""
    k = np.arange(1, length + 1, dtype=np.float64)
    if tau > 0:
        return np.exp(-k / float(tau)).astype(np.float32)
    return (1.0 - k / length).astype(np.float32)


def window_pieces(
    book: np.ndarray,
    members: int,
    poses: list[np.ndarray],
    masks: list[np.ndarray],
    block: int = 4096,
) -> list[np.ndarray]:
    """The piece of every fully known window of each sequence, a list of (N_i,) int64 (empty for
    a sequence too short or with no such window): the cluster of the window's nearest codebook
    row, as ``DanceModel.piece_labels`` names it. ``piece_genres`` counts them."""
    length = book.shape[1] - 1
    rows = book.reshape(len(book), -1).astype(np.float32)
    rr = (rows * rows).sum(1)
    out = []
    for p, m in zip(poses, masks):
        try:
            X = piece_windows([p], [m], length)
        except ValueError:  # too short, or no fully known window in this sequence
            out.append(np.zeros(0, np.int64))
            continue
        X = X.reshape(len(X), -1)
        q = [(rr[None] - 2.0 * (X[i : i + block] @ rows.T)).argmin(1) // members
             for i in range(0, len(X), block)]  # fmt: skip
        out.append(np.concatenate(q).astype(np.int64))
    return out


def piece_genres(
    pieces: list[np.ndarray], genres: list[int], n_genres: int, n_pieces: int, alpha: float = 1.0
) -> np.ndarray:
    """How typical each piece is of each genre, (Q, G) float32: log p(piece | genre) - log
    p(piece) over the windows' pieces of the sequences (``window_pieces``; sequence i of genre
    index ``genres[i]``), with ``alpha`` added to every count. The genre prior of
    ``ModelConfig.piece_genre`` adds the column of the genre the music estimator names; with
    each training song as its own "genre" it is the table of the song prior (``piece_song``)."""
    Q = n_pieces
    counts = np.zeros((Q, n_genres), np.float64)
    for q, g in zip(pieces, genres):
        np.add.at(counts[:, g], q, 1.0)
    p_qg = (counts + alpha) / (counts.sum(0) + alpha * Q)
    p_q = (counts.sum(1) + alpha) / (counts.sum() + alpha * Q)
    return (np.log(p_qg) - np.log(p_q)[:, None]).astype(np.float32)


def piece_transitions(
    pieces: list[np.ndarray],
    masks: list[np.ndarray],
    length: int,
    n_pieces: int,
    alpha: float = 1.0,
) -> np.ndarray:
    """How often each piece follows each other in the dances, (Q, Q) float32: row q is log
    p(next piece | piece q) - log p(next piece), over every pair of fully known windows of a
    sequence ``length`` frames apart (the piece a stream dances next), with ``alpha`` added to
    every count. ``pieces`` are ``window_pieces`` of the sequences whose ``masks`` these are (one
    label per window of ``window_starts``). The transition prior of ``ModelConfig.piece_next``
    adds the row of the piece being danced."""
    Q = n_pieces
    counts = np.zeros((Q, Q), np.float64)
    for q, m in zip(pieces, masks):
        starts = window_starts(m, length)
        if len(starts) != len(q):
            raise ValueError(f"{len(q)} piece labels for {len(starts)} windows")
        at = np.searchsorted(starts, starts + length)  # the window a piece later, if known
        ok = at < len(starts)
        ok[ok] = starts[at[ok]] == starts[ok] + length
        np.add.at(counts, (q[ok], q[at[ok]]), 1.0)
    p_next = (counts + alpha) / (counts.sum(1, keepdims=True) + alpha * Q)
    p_q = (counts.sum(0) + alpha) / (counts.sum() + alpha * Q)
    return (np.log(p_next) - np.log(p_q)[None]).astype(np.float32)


def pace_weights(channels: list[str], pose_mean: np.ndarray, pose_std: np.ndarray) -> np.ndarray:
    """(3, P) float32: how ``pace_speed`` reads a normalised frame and its change from the frame
    before, so that the pace follows the joints' speed in the world (m a frame, over the whole
    body). Row 0 weighs the changes of the channels that place the body (the pose's std, back to
    metres; 0 on the root's step and turn, ``JOIN_FREE``). Rows 1 and 2 read the step and turn
    themselves, velocities (row 2: the normalised value of standing still): the step moves every
    joint (sqrt(J) times its std) and the turn moves each joint by its distance from the root
    (sqrt(J) times the mean pose's radius about the root, times its std)."""
    mean, std = np.asarray(pose_mean, np.float64), np.asarray(pose_std, np.float64)
    joints = [c for c in channels if not c.startswith("root_")]
    J = max(1, len(joints) // 3)
    flat = [i for i, c in enumerate(channels) if c.endswith((".x", ".z")) and c in joints]
    radius = np.sqrt((mean[flat] ** 2).sum() / J) if flat else 0.0
    w = np.zeros((3, len(channels)), np.float64)
    for i, c in enumerate(channels):
        if c not in JOIN_FREE:
            w[0, i] = std[i]
        else:
            w[1, i] = np.sqrt(J) * std[i] * (radius if c == "root_dyaw" else 1.0)
            w[2, i] = -mean[i] / std[i]
    return w.astype(np.float32)


def pace_speed(change: np.ndarray, frame: np.ndarray, weights: np.ndarray) -> np.ndarray:
    """The pace of normalised frames ``frame`` (..., P) that changed by ``change`` from the frame
    before (``pace_weights``: the norm of the body's motion in the world, m a frame), as the
    live step measures each frame."""
    w = np.asarray(weights, np.float32)
    a = np.asarray(change, np.float32) * w[0]
    b = (np.asarray(frame, np.float32) - w[2]) * w[1]
    return np.sqrt((a * a).sum(-1) + (b * b).sum(-1))


def piece_speeds(book: np.ndarray, members: int, weights: np.ndarray) -> np.ndarray:
    """(Q,) float32: each piece's log mean pace over its frames and members, less the mean over
    the pieces (the pace prior lowers the fast pieces' logits after a fast run, the slow ones'
    after a slow run)."""
    Q = len(book) // members
    pace = pace_speed(np.diff(book, axis=1), book[:, 1:], weights)
    logs = np.log(np.maximum(pace.reshape(Q, members, -1).mean((1, 2)), 1e-8)).astype(np.float64)
    return (logs - logs.mean()).astype(np.float32)


def pace_reference(poses: list[np.ndarray], masks: list[np.ndarray], weights: np.ndarray) -> float:
    """The training dances' mean pace: ``pace_speed`` of every frame whose frame before is fully
    known too, of the normalised ``poses``."""
    total, n = 0.0, 0
    for p, m in zip(poses, masks):
        known = np.asarray(m, bool).all(axis=1)
        both = known[1:] & known[:-1]
        if both.any():
            pace = pace_speed(np.diff(p, axis=0)[both], np.asarray(p)[1:][both], weights)
            total += float(pace.astype(np.float64).sum())
            n += int(both.sum())
    if not n:
        raise ValueError("no two fully known frames in a row to measure the pace from")
    return total / n


def genre_pace_references(
    poses: list[np.ndarray], masks: list[np.ndarray], genres: list[int], n_genres: int,
    weights: np.ndarray,
) -> np.ndarray:  # fmt: skip
    """(G,) float32: ``pace_reference`` of the training dances of each genre (``genres[i]`` is
    dance i's), the mean pace of all of them for a genre without a dance."""
    every = pace_reference(poses, masks, weights)
    out = np.full(n_genres, every, np.float64)
    for g in range(n_genres):
        mine = [i for i, k in enumerate(genres) if k == g]
        if mine:
            out[g] = pace_reference([poses[i] for i in mine], [masks[i] for i in mine], weights)
    return out.astype(np.float32)


def genre_leans(
    pieces: list[np.ndarray], genres: list[int], table: np.ndarray, n_genres: int
) -> np.ndarray:
    """(G,) float32: how far the training dances lean towards their own genre, each genre's
    mean over its dances of the mean ``table`` value (``piece_genres``: log p(piece | genre) -
    log p(piece)) of the pieces of the dance's windows (``window_pieces``; dance i of genre index
    ``genres[i]``), 0 for a genre without a dance. The genre hold (``ModelConfig.piece_genre_hold``)
    holds a stream to a share of its genre's figure. On the shipped data: cha-cha 1.86, rumba
    1.01, tango 2.64, waltz 0.53 (the waltz is two thirds of the windows, so that its pieces'
    values are small)."""
    out = np.zeros(n_genres, np.float64)
    for g in range(n_genres):
        mine = [float(table[q, g].mean()) for q, k in zip(pieces, genres) if k == g and len(q)]
        if mine:
            out[g] = np.mean(mine)
    return out.astype(np.float32)


def pace_targets(pace_ref: np.ndarray, genre_refs: np.ndarray, weight: float) -> np.ndarray:
    """(G,) float32: the pace prior's reference while each genre is named (``piece_pace_genre``
    at ``weight``): exp(log pace_ref + weight min(log genre_refs - log pace_ref, 0)). A genre
    slower than the training dances on average is held near its own pace; a faster one at the
    training dances' (pace_ref), as with no genre: with the fast genres' own references the
    long streams ran above 2x of the data's mean joint speed in 51 of 3540 10-s windows over
    ten seeds, against 1 with this ceiling and 6 with no genre (models/README.md, "The pace of
    the genre heard"). The compiled step and the torch step both read these numbers."""
    base = np.log(np.float64(np.asarray(pace_ref, np.float64).reshape(-1)[0]))
    logs = np.log(np.asarray(genre_refs, np.float64))
    return np.exp(base + float(weight) * np.minimum(logs - base, 0.0)).astype(np.float32)


__all__ = [
    "JOIN_FREE",
    "draw_piece",
    "fade",
    "fit_pieces",
    "genre_leans",
    "genre_pace_references",
    "join_mask",
    "pace_reference",
    "pace_weights",
    "pace_speed",
    "pace_targets",
    "peak_per_minute",
    "phase_costs",
    "piece_genres",
    "piece_phases",
    "piece_speeds",
    "piece_transitions",
    "piece_windows",
    "repeat_phase",
    "window_pieces",
    "window_sources",
    "window_starts",
]
