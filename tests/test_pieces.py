"""The piece head: a codebook of real motion pieces, labels, draws, playback and training."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import torch

from livedance.errors import ConfigError
from livedance.model.checkpoint import load_checkpoint
from livedance.model.config import DRAW_SETTINGS
from livedance.model.network import DanceModel, ModelConfig
from livedance.model.pieces import (
    JOIN_FREE,
    _cluster_sums,
    draw_piece,
    fade,
    fit_pieces,
    genre_leans,
    genre_pace_references,
    join_mask,
    pace_reference,
    pace_speed,
    pace_targets,
    pace_weights,
    piece_genres,
    piece_speeds,
    piece_transitions,
    piece_windows,
    window_pieces,
    window_starts,
)
from livedance.model.poses import pose_channel_names
from livedance.skeleton import DWM23
from livedance.train.loop import Prepared, chunk_labels, train_model, with_piece_labels
from tests.test_train import dwm_sequences, tiny_train

P = 73


def wavy(frames: int, freq: float, seed: int) -> np.ndarray:
    """A pose stream (frames, P) whose channels swing at ``freq`` cycles a frame."""
    rng = np.random.default_rng(seed)
    t = np.arange(frames)[:, None]
    return (np.sin(2 * np.pi * freq * t + rng.uniform(0, 6, P)) * rng.uniform(0.5, 1.5, P)).astype(
        np.float32
    )


def test_the_models_own_temperature_multiplies_the_users() -> None:
    feats = torch.randn(90, 28)

    def pieces(model: DanceModel, temperature: float) -> list[int]:
        st, out = model.init_state(1), []
        for i, x in enumerate(feats):
            u = float(np.random.default_rng(i).random())
            _, st = model.step(x, st, temperature=temperature, draws=(u, np.zeros(P)))
            out.append(int(st["piece"][0]))
        return out

    sharp, plain = piece_model(Q=7, temperature=0.5), piece_model(Q=7)
    with torch.no_grad():
        plain.head.weight.mul_(20.0)
        sharp.head.weight.mul_(20.0)
    assert pieces(sharp, 1.0) == pieces(plain, 0.5)
    assert pieces(sharp, 1.0) != pieces(plain, 1.0)


def test_pieces_are_real_windows_of_the_dances_and_the_same_for_a_seed() -> None:
    poses = [wavy(120, 0.05, 0), wavy(90, 0.13, 1)]
    masks = [np.ones_like(p, bool) for p in poses]
    masks[1][40] = False  # a frame with an unknown channel: no window may hold it
    wins = piece_windows(poses, masks, 4)
    assert wins.shape == (116 + 86 - 5, 5, P)  # 5-frame windows, less the 5 that hold frame 40
    book = fit_pieces(poses, masks, 6, 4, seed=2)
    assert book.shape == (6, 5, P) and book.dtype == np.float32
    flat = wins.reshape(len(wins), -1)
    for piece in book.reshape(6, -1):  # every piece is one of the windows, not an average
        assert (np.abs(flat - piece).max(1) == 0).any()
    np.testing.assert_array_equal(book, fit_pieces(poses, masks, 6, 4, seed=2))
    assert not np.array_equal(book, fit_pieces(poses, masks, 6, 4, seed=3))
    with pytest.raises(ValueError, match="too few"):
        fit_pieces([wavy(8, 0.1, 0)], [np.ones((8, P), bool)], 6, 4)


def test_members_are_windows_of_their_cluster_that_start_apart() -> None:
    poses = [wavy(200, 0.05, 0), wavy(150, 0.13, 1)]
    masks = [np.ones_like(p, bool) for p in poses]
    one = fit_pieces(poses, masks, 5, 4, seed=2)
    three = fit_pieces(poses, masks, 5, 4, seed=2, members=3)
    assert three.shape == (15, 5, P)
    np.testing.assert_array_equal(three[::3], one)  # each cluster's first member: its medoid
    flat = piece_windows(poses, masks, 4).reshape(-1, 5 * P)
    for row in three.reshape(15, -1):
        assert (np.abs(flat - row).max(1) == 0).any()  # every member is a real window
    starts = three[:, 0].reshape(5, 3, P)
    assert all(len({r.tobytes() for r in c}) > 1 for c in starts)  # members start apart


def test_a_draw_dances_the_member_that_starts_nearest_the_pose_and_labels_name_clusters() -> None:
    model = piece_model(Q=2, n=3, members=3)
    book = model.piece_book  # rows 0-2: cluster 0, rows 3-5: cluster 1
    st = model.init_state(1)
    st["prev"] = book[4, 0][None].clone() + 0.01  # next to member 1 of cluster 1
    with torch.no_grad():
        model.head.weight.zero_()
        model.head.bias.copy_(torch.tensor([-50.0, 50.0]))  # cluster 1, surely
    y, st = model.step(torch.zeros(28), st, draws=(0.5, np.zeros(P)))
    assert int(st["piece"][0]) == 4
    torch.testing.assert_close(y, book[4, 1] + 0.01 * (2 / 3))
    model.config.piece_velocity = 1e6  # now the first change decides: member 2 moves as the dance
    for at, want in ((1, 4), (0, 5)):  # mid-piece no new choice; at a piece's start member 2
        st["piece_at"] = torch.full((1,), at)
        st["prev"] = book[4, 0][None].clone()
        st["piece_vel"] = (book[5, 1] - book[5, 0])[None].clone()
        _, st = model.step(torch.zeros(28), st, draws=(0.5, np.zeros(P)))
        assert int(st["piece"][0]) == want
    stream = torch.cat([book[5], book[1]])  # member 2 of cluster 1, then member 1 of cluster 0
    lab = model.piece_labels(stream[None])[0]
    assert lab[1] == 1 and lab[5] == 0


def test_draws_follow_the_logits_and_the_temperature() -> None:
    logits = np.log(np.array([0.1, 0.6, 0.3]))
    assert draw_piece(logits, 0.0, 0.01) == 1  # temperature 0: the likeliest
    assert [draw_piece(logits, 1.0, u) for u in (0.05, 0.2, 0.69, 0.71, 0.99)] == [0, 1, 1, 2, 2]
    rng = np.random.default_rng(0)
    cold = np.bincount([draw_piece(logits, 0.3, u) for u in rng.random(2000)], minlength=3)
    warm = np.bincount([draw_piece(logits, 1.0, u) for u in rng.random(2000)], minlength=3)
    assert cold[1] > warm[1] > 0.5 * 2000  # a lower temperature sharpens the choice


def piece_model(
    Q: int = 4, n: int = 3, tau: float = 0.0, temperature: float = 1.0, members: int = 1
) -> DanceModel:
    torch.manual_seed(0)
    cfg = ModelConfig(arch="lstm-sa", n_features=28, pose_dim=P, hidden=8, lookback=3,
                      pieces=Q, piece_length=n, piece_fade=tau, piece_members=members,
                      piece_temperature=temperature)  # fmt: skip
    model = DanceModel(cfg).eval()
    with torch.no_grad():
        model.piece_book.copy_(torch.randn(Q * members, n + 1, P))
        if tau:
            model.piece_join.copy_(torch.from_numpy(join_mask(pose_channel_names(DWM23))))
    return model


def test_labels_name_the_piece_that_starts_at_each_frame() -> None:
    model = piece_model()
    book = model.piece_book
    stream = torch.cat([book[2], book[0], book[3]])  # windows of 4 frames: pieces 2, 0, 3
    lab = model.piece_labels(stream[None])[0]
    assert lab.shape == (12,)
    assert lab[1] == 2 and lab[5] == 0 and lab[9] == 3  # each after the frame before it
    assert lab[0] == -1 and (lab[10:] == -1).all()  # no whole window: no label
    mask = torch.ones_like(stream, dtype=torch.bool)[None]
    mask[0, 6, 5] = False
    masked = model.piece_labels(stream[None], mask)[0]
    assert (masked[4:8] == -1).all() and masked[1] == 2 and masked[9] == 3


def test_chunk_labels_cut_from_the_sequences_are_the_chunks_own() -> None:
    model = piece_model(Q=4, n=3)
    book = model.piece_book
    order = [2, 0, 3, 1, 1, 2, 0, 3, 3, 0]  # a dance of whole pieces, each a window of 4 frames
    poses = torch.cat([book[q] for q in order]) + 0.05 * torch.randn(4 * len(order), P)
    mask = torch.ones_like(poses, dtype=torch.bool)
    mask[17, 3] = mask[30, 60] = False  # unknown channels: no label for the windows over them
    data = with_piece_labels(model, [Prepared("s", torch.zeros(len(poses), 28), poses, mask)])
    assert (data[0].labels >= 0).sum() > 20
    for length in (3, 4, 9, 40):  # a chunk no longer than a piece has no whole window at all
        starts = [(data[0], s) for s in range(len(poses) - length + 1)]
        chunks = torch.stack([poses[s : s + length] for _, s in starts])
        masks = torch.stack([mask[s : s + length] for _, s in starts])
        want = model.piece_labels(chunks, masks)
        assert torch.equal(chunk_labels(starts, length, 3), want), length
    assert chunk_labels([(Prepared("s", poses, poses, mask), 0)], 9, 3) is None  # none to cut


def test_the_codebooks_cluster_sums_are_np_add_at_s_floats() -> None:
    rng = np.random.default_rng(0)
    X = (rng.standard_normal((3000, 40)) * 3).astype(np.float32)
    label = rng.integers(0, 50, len(X))
    label[label == 7] = 8  # a cluster without a member
    n = np.bincount(label, minlength=50)
    want = np.zeros((50, 40))
    np.add.at(want, label, X)
    got = _cluster_sums(X, label, n)
    assert got.shape == (49, 40) and np.array_equal(got, want[n > 0])


def test_a_stream_dances_each_drawn_piece_to_its_end_then_draws_the_next() -> None:
    model = piece_model(n=3)
    book = model.piece_book
    st = model.init_state(1)
    prev0 = st["prev"][0].clone()
    frames, pieces = [], []
    for x in torch.randn(9, 28):
        y, st = model.step(x, st, temperature=1.0, draws=(0.4, np.zeros(P)))
        frames.append(y)
        pieces.append(int(st["piece"][0]))
    assert pieces[0] == pieces[1] == pieces[2] and pieces[3] == pieces[4] == pieces[5]
    k = pieces[0]
    off = prev0 - book[k, 0]  # the join: offset from the frame before the piece, fading out
    for i in range(3):
        torch.testing.assert_close(frames[i], book[k, i + 1] + off * (1 - (i + 1) / 3))
    torch.testing.assert_close(frames[2], book[k, 3])  # the piece ends on the real frame
    k2 = pieces[3]
    torch.testing.assert_close(frames[3], book[k2, 1] + (frames[2] - book[k2, 0]) * (2 / 3))
    np.testing.assert_allclose(fade(3), [2 / 3, 1 / 3, 0])


def test_a_slow_fade_carries_the_offset_on_and_leaves_the_root_velocities_alone() -> None:
    model = piece_model(n=3, tau=4.0)
    book = model.piece_book
    st = model.init_state(1)
    st["prev"] = torch.full((1, P), 0.5)
    frames, pieces = [], []
    for x in torch.randn(6, 28):
        prev = st["prev"][0].clone()
        y, st = model.step(x, st, draws=(0.4, np.zeros(P)))
        frames.append(y)
        pieces.append((int(st["piece"][0]), prev))
    a = np.exp(-1 / 4)
    k, prev0 = pieces[0]
    off = prev0 - book[k, 0]
    free = [pose_channel_names(DWM23).index(c) for c in JOIN_FREE]
    off[free] = 0.0  # the root's step and turn are the piece's own
    for i in range(3):
        torch.testing.assert_close(frames[i], book[k, i + 1] + off * a ** (i + 1))
    k2, prev3 = pieces[3]
    off2 = prev3 - book[k2, 0]  # the next piece joins on from what is left of it
    off2[free] = 0.0
    torch.testing.assert_close(frames[3], book[k2, 1] + off2 * a)
    assert float(off2[:69].abs().sum()) > 0


@pytest.mark.parametrize(
    ("temperature", "tau", "own", "members"),
    [
        (1.0, 0.0, 1.0, 1),
        (0.5, 0.0, 1.0, 1),
        (0.0, 0.0, 1.0, 1),
        (1.0, 6.0, 1.0, 1),
        (2.0, 0.0, 0.25, 1),
        (1.0, 6.0, 1.0, 3),
        (1.0, 6.0, 1.0, -3),  # members matched on the last change too
    ],
)
def test_the_compiled_step_draws_and_dances_the_pieces_the_torch_step_does(
    temperature: float, tau: float, own: float, members: int
) -> None:
    from livedance.model.faststep import FastStep
    from livedance.model.sampling import Draws

    model = piece_model(Q=7, n=3, tau=tau, temperature=own, members=abs(members))
    model.config.piece_velocity = 4.0 if members < 0 else 0.0
    with torch.no_grad():  # livelier logits than the initial ones, so that the draws vary
        model.head.weight.mul_(20.0)
    feats = np.random.default_rng(1).normal(size=(60, 28)).astype(np.float32)
    fs = FastStep(model)
    st = fs.init_state()
    st.seed(5)
    st.temperature[0] = temperature
    out, pieces = [], []
    for f in feats:
        out.append(fs.step(f, st))
        pieces.append(int(st.piece[0]))
    draws, s = Draws(5, P), model.init_state(1)
    ref, ref_pieces = [], []
    for f in feats:
        y, s = model.step(torch.from_numpy(f), s, temperature=temperature, draws=draws.next())
        ref.append(y.numpy())
        ref_pieces.append(int(s["piece"][0]))
    assert pieces == ref_pieces
    assert len(set(pieces)) > (1 if temperature else 0)
    np.testing.assert_allclose(np.stack(out), np.stack(ref), rtol=1e-4, atol=1e-4)


def test_piece_genres_say_how_typical_each_piece_is_of_each_genre() -> None:
    a, b = wavy(60, 0.05, 0), wavy(60, 0.21, 1)  # two "genres", each dancing its own motion
    known = np.ones((60, P), bool)
    book = fit_pieces([a, b], [known, known], count=4, length=3, seed=0)
    table = piece_genres(window_pieces(book, 1, [a, b, b], [known] * 3), [0, 1, 1], 3, 4)
    assert table.shape == (4, 3) and table.dtype == np.float32
    p_q = np.exp(table[:, 2])  # genre 2 has no windows: p(piece | 2) is uniform, 1 / Q
    p_q = 1.0 / (4 * p_q)  # so its column is -log(Q p(piece)): p(piece) from it
    assert p_q.sum() == pytest.approx(1.0, abs=1e-5)
    for g in (0, 1):  # each genre's column is a distribution over the pieces times 1 / p(piece)
        assert (np.exp(table[:, g]) * p_q).sum() == pytest.approx(1.0, abs=1e-5)
    mine = [int(np.argmax(table[:, g])) for g in (0, 1)]  # each genre's most typical piece ...
    for g, q in zip((0, 1), mine):  # ... is one of its own dance's windows
        own = piece_windows([(a, b)[g]], [known], 3).reshape(-1, 4 * P)
        other = piece_windows([(b, a)[g]], [known], 3).reshape(-1, 4 * P)
        row = book[q].reshape(-1)
        assert ((own - row) ** 2).sum(1).min() < ((other - row) ** 2).sum(1).min()


def both_steps(model: DanceModel, feats: np.ndarray, temperature: float = 1.0):
    """``feats`` (T, 28) raw through ``model``'s compiled step and its torch step, seed 5 each:
    (the compiled step's poses (T, P), its state, the torch step's poses, its state)."""
    from livedance.features import FeatureConfig
    from livedance.model.faststep import FastStep
    from livedance.model.sampling import ContextState, Draws, context_indices

    fs = FastStep(model)
    st = fs.init_state()
    st.seed(5)
    st.temperature[0] = temperature
    out = np.stack([fs.step(f, st) for f in feats])
    draws, s = Draws(5, P), model.init_state(1)
    ctx = ContextState(context_indices(FeatureConfig().names), 4, 28)
    ref = []
    for f in feats:
        x = torch.from_numpy(np.concatenate([f, ctx.update(f)]).astype(np.float32))
        y, s = model.step(x, s, temperature=temperature, draws=draws.next())
        ref.append(y.numpy())
    return out, st, np.stack(ref), s


def genre_piece_model(
    weight: float,
    G: int = 3,
    song: float = 0.0,
    S: int = 4,
    pace: float = 0.0,
    next: float = 0.0,
    pace_genre: float = 0.0,
    hold: float = 0.0,
    ramp: float = 0.0,
    start: float = 0.0,
    release: float = 0.0,
    phase: float = 0.0,
    phase_member: float = 0.0,
) -> DanceModel:
    """A small piece model with the genre prior at ``weight`` (its hold at ``hold``), the song
    prior at ``song`` (``S`` songs), the pace prior at ``pace`` (its genre's reference at
    ``pace_genre``) and the transition prior at ``next`` (``release``: letting go of a piece
    of another genre) and the phase prior at ``phase`` (``phase_member`` in the member's
    choice), its tables and songs drawn at random."""
    torch.manual_seed(0)
    cfg = ModelConfig(arch="lstm-sa", n_features=28, pose_dim=P, hidden=8, lookback=3,
                      context=4, context_means=True, genre_input=G, pieces=6, piece_length=3,
                      piece_fade=6.0, piece_members=2, piece_genre=weight, piece_song=song,
                      piece_songs=S if song else 0, piece_pace=pace, piece_pace_tau=5.0,
                      piece_pace_band=0.1, piece_next=next, piece_pace_genre=pace_genre,
                      piece_pace_genre_tau=10.0, piece_genre_hold=hold, piece_genre_hold_tau=5.0,
                      piece_genre_hold_share=0.8, piece_genre_ramp=ramp,
                      piece_genre_start=start, piece_next_release=release,
                      piece_phase=phase, piece_phase_member=phase_member)  # fmt: skip
    model = DanceModel(cfg).eval()
    rng = np.random.default_rng(2)
    with torch.no_grad():
        model.piece_book.copy_(torch.randn(12, 4, P))
        model.piece_join.copy_(torch.from_numpy(join_mask(pose_channel_names(DWM23))))
        model.genre_w.copy_(torch.from_numpy(rng.normal(size=model.genre_w.shape) * 3))
        if weight:
            model.piece_genre.copy_(torch.from_numpy(rng.normal(size=(6, G)) * 2))
        if song:
            model.piece_song.copy_(torch.from_numpy(rng.normal(size=(6, S)) * 2))
            model.song_context.copy_(torch.from_numpy(rng.normal(size=(S, cfg.context_dim))))
        if pace:
            names = pose_channel_names(DWM23)
            weights = pace_weights(names, rng.normal(size=P) * 0.3, rng.uniform(0.05, 0.2, P))
            model.pace_weights.copy_(torch.from_numpy(weights))
            model.piece_speed.copy_(torch.from_numpy(piece_speeds(model.piece_book.numpy(), 2,
                                                                  weights)))  # fmt: skip
            model.pace_ref.fill_(0.3)
        if pace_genre:  # one genre at half the data's pace, one at twice it, one as the data
            model.pace_genre_ref.copy_(torch.tensor([0.15, 0.6, 0.3]))
        if hold:  # how far each genre's dances lean to it
            model.genre_lean_ref.copy_(torch.tensor([1.0, 0.5, 2.0]))
        if next:
            ahead = 4.0 * np.roll(np.eye(6), 1, axis=1)  # each piece is followed by the next
            model.piece_next.copy_(torch.from_numpy(rng.normal(size=(6, 6)) + ahead))
        if phase:  # each row starts and ends at a phase of its bar
            a, b = rng.uniform(-np.pi, np.pi, size=(2, 12))
            table = np.stack([np.cos(a), np.sin(a), np.cos(b), np.sin(b)], 1)
            model.piece_phase.copy_(torch.from_numpy(table.astype(np.float32)))
            model.phase_genres.copy_(torch.tensor([0.0, 1.0, 1.0]))  # genre 0 without a bar
    return model


def test_the_genre_prior_raises_the_pieces_of_the_genre_the_music_estimator_names() -> None:
    model = genre_piece_model(2.0)
    genre_p = torch.tensor([[0.2, 0.5, 0.3], [0.6, 0.1, 0.3]])
    bias = model._genre_bias(genre_p)
    np.testing.assert_array_equal(bias[0].numpy(), 2.0 * model.piece_genre[:, 1].numpy())
    np.testing.assert_array_equal(bias[1].numpy(), 2.0 * model.piece_genre[:, 0].numpy())
    with pytest.raises(ValueError, match="piece_genre needs"):
        ModelConfig(pieces=4, piece_genre=1.0)  # no genre estimator to name a genre
    with pytest.raises(ValueError, match="must not be"):
        ModelConfig(pieces=4, genre_input=2, context=2, piece_genre=-1.0)


def test_the_genre_prior_grows_as_the_stream_hears_the_song() -> None:
    """piece_genre_ramp: from piece_genre_start at a fresh stream to piece_genre once the steady
    genre reading is full, with the ramp's power of its mass; the compiled step alike."""
    model = genre_piece_model(4.0, pace=5.0, pace_genre=1.0, ramp=2.0, start=0.5)
    genre_p = torch.tensor([[0.2, 0.5, 0.3]] * 3)
    avg = torch.tensor([[0.0, 0.0, 0.0], [0.1, 0.2, 0.2], [0.3, 0.4, 0.3]])  # mass 0, 0.5, 1
    bias = model._genre_bias(genre_p, avg).numpy()
    table = model.piece_genre[:, 1].numpy()
    for row, w in zip(bias, (0.5, 0.5 + 3.5 * 0.25, 4.0)):
        np.testing.assert_allclose(row, w * table, rtol=1e-6)
    state = model.init_state(1)
    assert float(state["genre_avg"].sum()) == 0.0  # a fresh stream starts at piece_genre_start
    feats = np.random.default_rng(1).normal(size=(120, 28)).astype(np.float32)
    outs = {}
    for ramp in (2.0, 0.0):
        model = genre_piece_model(4.0, pace=5.0, pace_genre=1.0, ramp=ramp, start=0.5)
        with torch.no_grad():
            model.head.weight.mul_(5.0)
        out, _, ref, _ = both_steps(model, feats)
        np.testing.assert_allclose(out, ref, rtol=1e-4, atol=1e-4)
        outs[ramp] = out
    assert not np.array_equal(outs[2.0], outs[0.0])  # the ramp changes the draws
    with pytest.raises(ValueError, match="piece_genre_ramp needs"):
        ModelConfig(pieces=4, genre_input=2, context=2, piece_genre=1.0, piece_genre_ramp=2.0)
    with pytest.raises(ValueError, match="must not be"):
        ModelConfig(pieces=4, genre_input=2, context=2, piece_genre=1.0, piece_genre_start=-1.0)


def test_the_song_prior_raises_the_pieces_of_the_training_song_that_sounds_nearest() -> None:
    model = genre_piece_model(0.0, song=1.5)
    F, songs = 28, model.song_context
    music = torch.zeros(3, F + model.config.context_dim)
    for row, k in enumerate((2, 0, 3)):  # a context a little off song k's, as the estimator sees it
        z = songs[k] + 0.1 * torch.randn(songs.shape[1])
        music[row, F:] = z * model.genre_std + model.genre_mean
    assert model.nearest_song(music).tolist() == [2, 0, 3]
    bias = model._song_bias(music)
    for row, k in enumerate((2, 0, 3)):
        np.testing.assert_array_equal(bias[row].numpy(), 1.5 * model.piece_song[:, k].numpy())
    with pytest.raises(ValueError, match="piece_song needs"):
        ModelConfig(pieces=4, piece_song=1.0)  # no estimator's normalisation to compare songs in
    with pytest.raises(ValueError, match="must not be"):
        ModelConfig(pieces=4, genre_input=2, context=2, piece_song=-1.0)
    with pytest.raises(ValueError, match="piece_songs"):  # how many songs: training says
        DanceModel(ModelConfig(pieces=4, genre_input=2, context=2, piece_song=1.0))


def test_song_contexts_are_each_songs_mean_context_after_the_warm_up() -> None:
    from livedance.model.sampling import CONTEXT_WARMUP, song_contexts

    rng = np.random.default_rng(0)
    long, short = rng.normal(size=(CONTEXT_WARMUP + 40, 5)), rng.normal(size=(30, 5))
    mean, std = rng.normal(size=5).astype(np.float32), rng.uniform(1, 2, 5).astype(np.float32)
    got = song_contexts([long, short], mean, std)
    assert got.shape == (2, 5) and got.dtype == np.float32
    want = ((long[CONTEXT_WARMUP:] - mean) / std).mean(0)
    np.testing.assert_allclose(got[0], want, rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(got[1], (short[-1] - mean) / std, rtol=1e-5, atol=1e-6)


def test_the_pace_reads_the_bodys_motion_in_the_world() -> None:
    names = pose_channel_names(DWM23)
    rng = np.random.default_rng(0)
    mean, std = rng.normal(size=P) * 0.3, rng.uniform(0.05, 0.2, P)
    w = pace_weights(names, mean, std)
    J, i = 23, {c: k for k, c in enumerate(names)}
    still = np.zeros(P, np.float32)
    for c in ("root_dx", "root_dz", "root_dyaw"):  # the normalised value of no step and no turn
        still[i[c]] = -mean[i[c]] / std[i[c]]
    assert pace_speed(np.zeros(P), still, w) == pytest.approx(0.0, abs=1e-6)
    moved = np.zeros(P, np.float32)  # the head 3 cm up: only that joint moves
    moved[i["head_a.y"]] = 0.03 / std[i["head_a.y"]]
    assert pace_speed(moved, still, w) == pytest.approx(0.03, rel=1e-4)
    step = still.copy()  # a 2 cm step: every joint moves 2 cm
    step[i["root_dx"]] += 0.02 / std[i["root_dx"]]
    assert pace_speed(np.zeros(P), step, w) == pytest.approx(0.02 * math.sqrt(J), rel=1e-4)
    turn = still.copy()  # a turn of 0.1 rad: each joint moves by its radius about the root
    turn[i["root_dyaw"]] += 0.1 / std[i["root_dyaw"]]
    flat = [k for k, c in enumerate(names) if c[-2:] in (".x", ".z") and not c.startswith("root")]
    radius = math.sqrt((mean[flat] ** 2).sum() / J)  # the mean pose's, about the root
    assert pace_speed(np.zeros(P), turn, w) == pytest.approx(0.1 * radius * math.sqrt(J), rel=1e-4)


def test_the_pace_follows_the_real_dances_joint_speed(dwm_dir) -> None:
    from livedance.data import load_dataset
    from livedance.eval.metrics import joint_speed
    from livedance.model.poses import encode_poses
    from livedance.train.loop import compute_norm

    seqs = load_dataset(str(dwm_dir), progress=False)[:6]
    norm = compute_norm(seqs, DWM23)
    w = pace_weights(pose_channel_names(DWM23), norm.pose_mean, norm.pose_std)
    paces, speeds = [], []
    for s in seqs:  # 10-s windows: the pace against the world joints' mean speed
        p, _ = encode_poses(s.poses, s.mask, s.root, DWM23)
        p = ((p - norm.pose_mean) / norm.pose_std).astype(np.float32)
        pace = pace_speed(np.diff(p, axis=0), p[1:], w)
        world = s.poses + (s.root[:, None] if s.root is not None else 0.0)
        speed = joint_speed(world, 25.0)[1:]
        for k in range(0, len(pace) - 250, 250):
            paces.append(pace[k : k + 250].mean())
            speeds.append(speed[k : k + 250].mean())
    assert len(paces) > 30
    assert np.corrcoef(paces, speeds)[0, 1] > 0.9


def test_piece_speeds_and_the_pace_reference() -> None:
    names = pose_channel_names(DWM23)
    w = pace_weights(names, np.zeros(P), np.ones(P))
    slow, fast = wavy(40, 0.02, 0), wavy(40, 0.2, 1)
    for a in (slow, fast):
        a[:, [names.index(c) for c in JOIN_FREE]] = 0.0  # no step and no turn: the body only
    known = np.ones((40, P), bool)
    book = np.stack([slow[:5], slow[10:15], fast[:5], fast[10:15]])  # 2 pieces of 2 members
    speeds = piece_speeds(book, 2, w)
    assert speeds.shape == (2,) and speeds.sum() == pytest.approx(0.0, abs=1e-6)
    assert speeds[1] > speeds[0] + 1.0  # the fast wave's piece is much the faster
    both = known.copy()
    both[20] = False  # a frame not fully known: neither change next to it is counted
    ref = pace_reference([slow], [both], w)
    pace = pace_speed(np.diff(slow, axis=0), slow[1:], w)
    keep = np.ones(39, bool)
    keep[[19, 20]] = False
    assert ref == pytest.approx(float(pace[keep].mean()), rel=1e-5)
    with pytest.raises(ValueError, match="two fully known frames"):
        pace_reference([slow[:1]], [known[:1]], w)


def test_the_pace_prior_lowers_fast_pieces_after_a_fast_run_and_slow_after_a_slow_one() -> None:
    model = genre_piece_model(0.0, pace=4.0)  # band 0.1, the data's pace 0.3
    speed = model.piece_speed
    pace = torch.tensor([0.3, 0.3 * math.exp(0.05), 0.3 * math.exp(0.6), 0.3 * math.exp(-0.6)])
    bias = model._pace_bias(pace)
    assert torch.equal(bias[0], torch.zeros(6)) and torch.equal(bias[1], torch.zeros(6))
    torch.testing.assert_close(bias[2], -4.0 * 0.5 * speed)  # fast: the faster pieces lowered
    torch.testing.assert_close(bias[3], 4.0 * 0.5 * speed)  # slow: the faster pieces raised
    a = math.exp(-1.0 / 5.0)  # the average pace, over 5 frames
    change, frame = torch.randn(2, P), torch.randn(2, P)
    got = model._pace(torch.tensor([0.3, 0.3]), change, frame)
    want = a * 0.3 + (1 - a) * pace_speed(change.numpy(), frame.numpy(), model.pace_weights.numpy())
    np.testing.assert_allclose(got.numpy(), want, rtol=1e-5)
    st = model.init_state(2)
    assert st["pace"].tolist() == pytest.approx([0.3, 0.3])  # a fresh stream: all the dances'
    with pytest.raises(ValueError, match="piece_pace needs"):
        ModelConfig(piece_pace=1.0)
    with pytest.raises(ValueError, match="must not be"):
        ModelConfig(pieces=4, piece_pace=1.0, piece_pace_band=-0.1)
    with pytest.raises(ValueError, match="at least 1"):
        ModelConfig(pieces=4, piece_pace=1.0, piece_pace_tau=0.5)


def test_the_pace_prior_can_hold_the_pace_of_the_genre_the_music_has_been_heard_as() -> None:
    names = pose_channel_names(DWM23)
    w = pace_weights(names, np.zeros(P), np.ones(P))
    slow, fast = wavy(40, 0.02, 0), wavy(40, 0.2, 1)
    known = [np.ones((40, P), bool)] * 3
    refs = genre_pace_references([slow, fast, slow], known, [0, 2, 0], 4, w)
    assert refs.dtype == np.float32 and refs.shape == (4,)
    assert refs[0] == pytest.approx(pace_reference([slow], known[:1], w), rel=1e-6)
    assert refs[2] == pytest.approx(pace_reference([fast], known[:1], w), rel=1e-6)
    every = pace_reference([slow, fast, slow], known, w)  # a genre with no dance: all of them
    assert refs[1] == pytest.approx(every, rel=1e-6) and refs[3] == refs[1]
    base, genre_refs = np.float32([0.3]), np.float32([0.3, 0.15, 0.6])
    np.testing.assert_allclose(pace_targets(base, genre_refs, 0.0), 0.3, rtol=1e-6)
    # a genre slower than the data is held to its own pace, a faster one to the data's
    np.testing.assert_allclose(pace_targets(base, genre_refs, 1.0), [0.3, 0.15, 0.3], rtol=1e-6)
    np.testing.assert_allclose(pace_targets(base, genre_refs, 0.5),
                               [0.3, 0.3 / math.sqrt(2), 0.3], rtol=1e-6)  # fmt: skip

    model = genre_piece_model(0.0, pace=4.0, pace_genre=1.0)  # band 0.1; genres at 0.5, 2, 1x
    speed = model.piece_speed
    pace = torch.tensor([0.6, 0.3, 0.3])  # twice the data's pace, then the data's: ...
    avg = torch.tensor([[0.3, 0.5, 0.2], [0.6, 0.1, 0.3], [0.2, 0.3, 0.5]])
    bias = model._pace_bias(pace, avg)
    assert torch.equal(bias[2], torch.zeros(6))  # ... as the data's genre's: let be
    over = math.log(2.0) - 0.1
    # the fast genre at its own pace is held back to the data's, as with no genre
    torch.testing.assert_close(bias[0], -4.0 * over * speed)
    assert torch.equal(model._pace_bias(pace[1:2], avg[:1]), torch.zeros(1, 6))
    torch.testing.assert_close(bias[1], -4.0 * over * speed)  # the slow genre: faster lowered
    a = math.exp(-1.0 / 10.0)  # the steady reading, over 10 frames, from none
    st = model.init_state(2)
    assert torch.equal(st["genre_avg"], torch.zeros(2, 3))
    p = torch.tensor([[0.2, 0.7, 0.1], [0.6, 0.1, 0.3]])
    torch.testing.assert_close(model._genre_avg(st["genre_avg"], p), (1 - a) * p)
    with pytest.raises(ValueError, match="piece_pace_genre needs"):
        ModelConfig(pieces=4, genre_input=2, context=2, piece_pace_genre=0.5)  # no pace prior
    with pytest.raises(ValueError, match="piece_pace_genre needs"):
        ModelConfig(pieces=4, piece_pace=1.0, piece_pace_genre=0.5)  # no genre estimator
    with pytest.raises(ValueError, match="in 0..1"):
        ModelConfig(pieces=4, genre_input=2, context=2, piece_pace=1.0, piece_pace_genre=1.5)
    with pytest.raises(ValueError, match="at least 1"):
        ModelConfig(pieces=4, genre_input=2, context=2, piece_pace=1.0, piece_pace_genre=0.5,
                    piece_pace_genre_tau=0.0)  # fmt: skip


def test_genre_leans_are_how_far_each_genres_dances_lean_to_their_genre() -> None:
    table = np.random.default_rng(3).normal(size=(4, 3)).astype(np.float32)
    pieces = [np.array([0, 1, 1]), np.array([2]), np.array([3, 3]), np.zeros(0, np.int64)]
    leans = genre_leans(pieces, [0, 0, 2, 1], table, 3)
    assert leans.dtype == np.float32 and leans.shape == (3,)
    want0 = (table[[0, 1, 1], 0].mean() + table[2, 0]) / 2  # the mean of its dances' means
    assert leans[0] == pytest.approx(want0, rel=1e-6)
    assert leans[2] == pytest.approx(table[3, 2], rel=1e-6)
    assert leans[1] == 0.0  # its one dance has no window: no lean to hold to


def test_the_genre_hold_pulls_a_dance_that_drifted_from_the_named_genre_back() -> None:
    model = genre_piece_model(2.0, hold=10.0)  # leans of the data 1, 0.5, 2; share 0.8
    table = model.piece_genre
    genre_p = torch.tensor([[0.6, 0.3, 0.1], [0.1, 0.8, 0.1], [0.1, 0.1, 0.8], [0.6, 0.3, 0.1]])
    lean = torch.tensor([[0.2, 0.0, 0.0], [0.0, 0.4, 0.0], [0.0, 0.0, 3.0], [0.0, 0.0, 0.0]])
    bias = model._hold_bias(genre_p, lean, torch.tensor([3, 0, 5, -1]))
    torch.testing.assert_close(bias[0], 10.0 * (0.8 - 0.2) * table[:, 0])  # short of 0.8 x 1
    assert torch.equal(bias[1], torch.zeros(6))  # at 0.8 x 0.5 already: the genre prior alone
    assert torch.equal(bias[2], torch.zeros(6))  # beyond its share: the same
    assert torch.equal(bias[3], torch.zeros(6))  # before the first draw: nothing danced yet
    st = model.init_state(2)  # a fresh stream is on target: no pull until it drifts
    torch.testing.assert_close(st["genre_lean"], torch.tensor([[0.8, 0.4, 1.6]] * 2))
    short = model._hold_bias(genre_p[:2], st["genre_lean"], torch.tensor([3, 0]))
    assert torch.equal(short, torch.zeros(2, 6))
    a = math.exp(-1.0 / 5.0)  # the lean of the pieces danced, over 5 frames: rows 3, 4 are
    got = model._lean(torch.zeros(2, 3), torch.tensor([3, 4]))  # clusters 1 and 2
    torch.testing.assert_close(got, (1 - a) * table[[1, 2]])
    with pytest.raises(ValueError, match="piece_genre_hold needs"):
        ModelConfig(pieces=4, genre_input=2, context=2, piece_genre_hold=1.0)  # no genre prior
    for bad in ({"piece_genre_hold": -1.0}, {"piece_genre_hold_tau": 0.5},
                {"piece_genre_hold_share": 1.5}):  # fmt: skip
        with pytest.raises(ValueError, match="piece_genre_hold"):
            ModelConfig(pieces=4, genre_input=2, context=2, piece_genre=1.0, **bad)


def test_window_starts_are_the_first_frames_of_the_known_windows() -> None:
    poses = wavy(30, 0.1, 0)
    known = np.ones((30, P), bool)
    known[12, 5] = False  # one unknown value: no window through frame 12
    starts = window_starts(known, 3)
    assert starts.tolist() == [*range(0, 9), *range(13, 27)]
    want = piece_windows([poses], [known], 3)
    np.testing.assert_array_equal(poses[starts[:, None] + np.arange(4)], want)
    assert window_starts(known[:3], 3).size == 0  # shorter than a window


def test_piece_transitions_say_which_piece_follows_which_in_the_dances() -> None:
    L, Q = 3, 4
    known = np.ones((40, P), bool)
    known[20] = False  # a gap: no pair of windows across it
    starts = window_starts(known, L)
    order = np.array([0, 2, 1, 3])  # the dance goes piece 0, 2, 1, 3, 0, ... every L frames
    labels = order[(starts // L) % 4]
    table = piece_transitions([labels], [known], L, Q, alpha=0.1)
    assert table.shape == (Q, Q) and table.dtype == np.float32
    for q in range(Q):  # each piece's likeliest next piece is the one the dance goes on with
        nxt = order[(int(np.flatnonzero(order == q)[0]) + 1) % 4]
        assert int(np.argmax(table[q])) == nxt and table[q, nxt] > 0 > table[q, q]
    counts = np.zeros((Q, Q))  # the counts, by hand: windows L frames apart, both known
    pos = {int(v): i for i, v in enumerate(starts)}
    for i, v in enumerate(starts):
        if int(v) + L in pos:
            counts[labels[i], labels[pos[int(v) + L]]] += 1
    p_next = (counts + 0.1) / (counts.sum(1, keepdims=True) + 0.4)
    p_q = (counts.sum(0) + 0.1) / (counts.sum() + 0.4)
    np.testing.assert_allclose(table, np.log(p_next) - np.log(p_q)[None], rtol=1e-5)
    with pytest.raises(ValueError, match="labels"):
        piece_transitions([labels[:-1]], [known], L, Q)


def test_the_transition_prior_raises_the_pieces_that_follow_the_one_being_danced() -> None:
    model = genre_piece_model(0.0, next=1.5)
    bias = model._next_bias(torch.tensor([-1, 0, 5, 8]))  # none yet, rows of clusters 0, 2, 4
    assert torch.equal(bias[0], torch.zeros(6))  # a fresh stream's first draw has no prior
    for row, q in ((1, 0), (2, 2), (3, 4)):  # two members a cluster: row 5 is cluster 2
        np.testing.assert_array_equal(bias[row].numpy(), 1.5 * model.piece_next[q].numpy())
    assert model.init_state(2)["piece"].tolist() == [-1, -1]
    with pytest.raises(ValueError, match="piece_next needs"):
        ModelConfig(piece_next=1.0)
    with pytest.raises(ValueError, match="must not be"):
        ModelConfig(pieces=4, piece_next=-1.0)


def test_the_transition_prior_lets_go_of_a_piece_of_another_genre_than_the_one_heard() -> None:
    model = genre_piece_model(1.0, next=1.5, pace=5.0, pace_genre=1.0, release=0.8)
    genre_of = model.piece_genre.argmax(1)  # each cluster's genre, by the genre prior's table
    q = int(torch.nonzero(genre_of == 0)[0])  # a cluster most typical of genre 0, danced
    piece = torch.full((5,), 2 * q)
    heard = torch.eye(3)[[0, 1, 1, 1, 1]]  # what the estimator names this frame ...
    steady = torch.eye(3)[[1, 1, 0, 2, 1]]  # ... and what the steady reading names,
    steady[4] *= 0.7  # ... in a stream's first seconds, before the reading has filled
    bias = model._next_bias(piece, heard, steady)
    row = 1.5 * model.piece_next[q]
    # its own genre heard: held; another named and read steadily: let go; the reading still
    # elsewhere, or not yet steady: held
    for r, held in ((0, True), (1, False), (2, True), (3, True), (4, True)):
        np.testing.assert_array_equal(bias[r].numpy(), row.numpy() if held else np.zeros(6))
    with pytest.raises(ValueError, match="piece_next_release needs"):
        genre_piece_model(1.0, next=1.5, release=0.8)  # no steady reading to agree with
    with pytest.raises(ValueError, match="piece_next_release must be in 0..1"):
        genre_piece_model(1.0, next=1.5, pace=5.0, pace_genre=1.0, release=1.5)


@pytest.mark.parametrize("temperature", [1.0, 0.5, 0.0])
def test_the_compiled_step_draws_with_the_priors_as_the_torch_step(temperature) -> None:
    from livedance.features import FeatureConfig
    from livedance.model.sampling import ContextState, context_indices

    feats = np.random.default_rng(1).normal(size=(90, 28)).astype(np.float32)
    ctx = ContextState(context_indices(FeatureConfig().names), 4, 28)
    music = torch.from_numpy(np.stack([np.concatenate([f, ctx.update(f)]) for f in feats]))
    runs = {}
    combos = ((0, 0, 0, 0, 0, 0), (3, 0, 0, 0, 0, 0), (0, 3, 0, 0, 0, 0), (3, 2, 0, 0, 0, 0),
              (0, 0, 5, 0, 0, 0), (3, 2, 20, 0, 0, 0), (0, 0, 0, 8, 0, 0), (3, 2, 20, 4, 0, 0),
              (0, 0, 5, 0, 1, 0), (3, 2, 20, 4, 1, 0), (0.5, 0, 0, 0, 0, 0),
              (0.5, 0, 0, 0, 0, 10), (3, 2, 20, 4, 1, 10))  # fmt: skip
    for weight, song, pace, nxt, pg, hold, release in [(*c, 0) for c in combos] + [
        (3, 2, 20, 4, 1, 0, 0.8)  # and the transition prior letting go of another genre's piece
    ]:
        model = genre_piece_model(weight, song=song, pace=pace, next=nxt, pace_genre=pg,
                                  hold=hold, release=release)  # fmt: skip
        with torch.no_grad():  # livelier logits than the initial ones, so that the draws vary
            model.head.weight.mul_(5.0)
            if hold:  # leans the genre prior alone does not reach, so that the hold acts
                model.genre_lean_ref.mul_(4.0)
            if song:  # songs that sound as the stream does at four moments: it nears each
                z = (music[[15, 40, 65, 85], 28:] - model.genre_mean) / model.genre_std
                model.song_context.copy_(z)
                assert len(set(model.nearest_song(music).tolist())) == 4
        out, st, ref, s = both_steps(model, feats, temperature)
        np.testing.assert_allclose(out, ref, rtol=1e-4, atol=1e-4)
        if pace:  # the average pace, frame after frame, as the torch step keeps it
            assert float(st.pace[0]) == pytest.approx(float(s["pace"][0]), rel=1e-4)
        if pg:  # ... and the steady genre reading
            np.testing.assert_allclose(st.genre_avg, s["genre_avg"][0].numpy(), rtol=1e-4)
            assert st.genre_avg.sum() > 0.5
        if hold:  # ... and the lean of the pieces danced
            np.testing.assert_allclose(st.genre_lean, s["genre_lean"][0].numpy(), rtol=1e-4,
                                       atol=1e-6)  # fmt: skip
            assert np.abs(st.genre_lean).max() > 0.1
        if release:
            released = out
        else:
            runs[weight, song, pace, nxt, pg, hold] = out
    for priors in ((3, 0, 0, 0, 0, 0), (0, 3, 0, 0, 0, 0), (3, 2, 0, 0, 0, 0), (0, 0, 5, 0, 0, 0),
                   (0, 0, 0, 8, 0, 0)):  # fmt: skip
        assert not np.array_equal(runs[0, 0, 0, 0, 0, 0], runs[priors])  # each changes pieces
    assert not np.array_equal(runs[3, 0, 0, 0, 0, 0], runs[3, 2, 0, 0, 0, 0])
    if temperature:  # all together (the likeliest piece can stay the genre's and song's)
        assert not np.array_equal(runs[0, 0, 5, 0, 0, 0], runs[0, 0, 5, 0, 1, 0])  # genre's pace
        assert not np.array_equal(runs[3, 2, 0, 0, 0, 0], runs[3, 2, 20, 0, 0, 0])
        assert not np.array_equal(runs[3, 2, 20, 0, 0, 0], runs[3, 2, 20, 4, 0, 0])
        assert not np.array_equal(runs[0.5, 0, 0, 0, 0, 0], runs[0.5, 0, 0, 0, 0, 10])  # hold
        assert not np.array_equal(runs[3, 2, 20, 4, 1, 0], released)  # the release


def test_piece_training_learns_the_pieces_and_its_dancer_is_seeded(tmp_path: Path) -> None:
    from livedance.features import FeatureConfig
    from livedance.model.checkpoint import save_checkpoint
    from livedance.model.dancer import Dancer

    seqs = dwm_sequences(4, frames=80)
    mc = ModelConfig(n_features=28, pose_dim=P, hidden=16, lookback=3, pieces=6, piece_length=4,
                     piece_fade=10.0)  # fmt: skip
    off = dict(velocity_weight=0.0, speed_weight=0.0, free_frames=0, lr=0.01, chunks_per_epoch=16)
    res = train_model(seqs[:2], seqs[2:], mc, tiny_train(epochs=6, **off), DWM23, progress=False)
    train = res.history["train"]
    assert all(math.isfinite(v) for v in train) and train[-1] < train[0]
    assert float(res.model.piece_book.abs().sum()) > 0  # the codebook was fitted
    join = res.model.piece_join.numpy()
    names = pose_channel_names(DWM23)
    assert [names[i] for i in np.flatnonzero(join == 0)] == list(JOIN_FREE)
    path = save_checkpoint(tmp_path / "p.pt", res.model, skeleton=DWM23,
                           feature_config=FeatureConfig(), norm=res.norm, rig=res.rig)  # fmt: skip
    d = Dancer(load_checkpoint(path, reader="numpy"))
    assert d.samples
    a, _ = d.generate(seqs[2].features, seed=3)
    b, _ = d.generate(seqs[2].features, seed=3)
    c, _ = d.generate(seqs[2].features, seed=4)
    assert a.shape == (80, 23, 3) and np.isfinite(a).all()
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)
    d.reset(3)
    stepped = np.stack([d.step(f)[0] for f in seqs[2].features])
    np.testing.assert_array_equal(stepped, a)  # the live step is what generate gives
    assert d.fast is not None
    slow, _ = Dancer(load_checkpoint(path), fast=False).generate(seqs[2].features, seed=3)
    np.testing.assert_allclose(slow, a, rtol=1e-4, atol=1e-4)  # the torch step: the same dance


@pytest.mark.parametrize(
    "change", [{}, {"burn_in": 6}, {"carry_chunks": 2}, {"chunk_end": 18, "grow_epochs": 2}]
)
def test_piece_training_with_the_labels_cut_from_the_sequences_is_training_without(
    monkeypatch, change: dict
) -> None:
    """The labels each step cuts from its sequences' (``with_piece_labels``) are the ones the
    model would find itself: the same weights, bit for bit, with the chunks started after a
    burn-in, carried on from chunk to chunk and growing."""
    import livedance.train.loop as loop

    seqs = dwm_sequences(4, frames=80)
    mc = ModelConfig(n_features=28, pose_dim=P, hidden=8, lookback=3, pieces=6, piece_length=4,
                     piece_fade=10.0)  # fmt: skip
    cfg = tiny_train(epochs=3, velocity_weight=0.0, speed_weight=0.0, free_frames=0, lr=0.01,
                     **change)  # fmt: skip
    cut = train_model(seqs[:2], seqs[2:], mc, cfg, DWM23, progress=False)
    monkeypatch.setattr(loop, "with_piece_labels", lambda model, data: data)  # found per step
    found = train_model(seqs[:2], seqs[2:], mc, cfg, DWM23, progress=False)
    assert cut.history["val"] == found.history["val"]
    a, b = cut.model.state_dict(), found.model.state_dict()
    for k in a:
        torch.testing.assert_close(a[k], b[k], rtol=0, atol=0)


def test_piece_training_stores_the_prior_tables_and_the_priors_leave_training_alone(
    tmp_path: Path,
) -> None:
    import dataclasses

    from livedance.features import FeatureConfig
    from livedance.model.checkpoint import save_checkpoint
    from livedance.model.dancer import Dancer
    from livedance.model.sampling import song_contexts
    from livedance.train.loop import prepare

    seqs = [dataclasses.replace(s, genre="RW"[i % 2]) for i, s in enumerate(dwm_sequences(5, 80))]
    off = dict(velocity_weight=0.0, speed_weight=0.0, free_frames=0, lr=0.01, chunks_per_epoch=8)
    runs = {}
    for weight, song in ((0.0, 0.0), (2.0, 1.5)):
        mc = ModelConfig(n_features=28, pose_dim=P, hidden=16, lookback=3, pieces=6,
                         piece_length=4, piece_fade=10.0, context=4, context_means=True,
                         genre_input=2, piece_genre=weight, piece_song=song,
                         piece_pace=song, piece_next=song,
                         piece_pace_genre=song / 3, piece_genre_hold=song * 4,
                         piece_phase=song * 10, piece_phase_member=song * 20,
                         tempo_follow=song)  # fmt: skip
        torch.manual_seed(0)
        runs[song] = train_model(seqs[:3], seqs[3:], mc, tiny_train(epochs=3, **off), DWM23,
                                 progress=False)  # fmt: skip
    a, b = runs[0.0].model.state_dict(), runs[1.5].model.state_dict()
    assert set(b) - set(a) == {"piece_genre", "piece_song", "song_context", "piece_speed",
                               "pace_weights", "pace_ref", "piece_next",
                               "pace_genre_ref", "genre_lean_ref", "piece_phase",
                               "phase_genres", "tempo_template", "tempo_genres"}  # fmt: skip
    for k in a:  # the priors act in the live step only: training gives the same weights
        torch.testing.assert_close(a[k], b[k], rtol=0, atol=0)
    other = {k: getattr(mc, k) * 0.5 or 0.5 for k in DRAW_SETTINGS}  # every draw setting
    other["tempo_gain"] = 1.1  # a gain's range is about 1 (config.MIN_GAIN..MAX_GAIN)
    torch.manual_seed(0)  # ... another value, the priors still on: the same tensors, tables too
    again = train_model(seqs[:3], seqs[3:], dataclasses.replace(mc, **other),
                        tiny_train(epochs=3, **off), DWM23, progress=False).model.state_dict()  # fmt: skip
    assert set(again) == set(b)
    for k in b:
        torch.testing.assert_close(again[k], b[k], rtol=0, atol=0)
    res = runs[1.5]
    assert res.model.config.piece_songs == 3  # one column and one context per training song
    for name, shape in (("piece_genre", (6, 2)), ("piece_song", (6, 3))):
        table = b[name].numpy()
        assert table.shape == shape and np.isfinite(table).all() and np.abs(table).max() > 0
    C = res.model.config.context_dim
    ctx = [d.features[:, 28:].numpy() for d in prepare(seqs[:3], res.norm, DWM23, 4, True)]
    want = song_contexts(ctx, b["genre_mean"].numpy(), b["genre_std"].numpy())
    assert want.shape == (3, C)
    np.testing.assert_array_equal(b["song_context"].numpy(), want)  # each training song's sound
    prepared = prepare(seqs[:3], res.norm, DWM23, 4, True)
    pw = pace_weights(pose_channel_names(DWM23), res.norm.pose_mean, res.norm.pose_std)
    np.testing.assert_array_equal(b["pace_weights"].numpy(), pw)
    ref = pace_reference(
        [d.poses.numpy() for d in prepared], [d.mask.numpy() for d in prepared], pw
    )
    assert float(b["pace_ref"][0]) == pytest.approx(ref, rel=1e-6)  # the training dances' pace
    genres = [["R", "W"].index(s.genre) for s in seqs[:3]]  # each genre's dances' pace
    np.testing.assert_array_equal(
        b["pace_genre_ref"].numpy(),
        genre_pace_references([d.poses.numpy() for d in prepared],
                              [d.mask.numpy() for d in prepared], genres, 2, pw),
    )  # fmt: skip
    np.testing.assert_array_equal(b["piece_speed"].numpy(),
                                  piece_speeds(b["piece_book"].numpy(), 1, pw))  # fmt: skip
    poses, masks = [d.poses.numpy() for d in prepared], [d.mask.numpy() for d in prepared]
    labels = window_pieces(b["piece_book"].numpy(), 1, poses, masks)
    np.testing.assert_array_equal(b["piece_next"].numpy(),
                                  piece_transitions(labels, masks, 4, 6))  # fmt: skip
    np.testing.assert_array_equal(b["genre_lean_ref"].numpy(),
                                  genre_leans(labels, genres, b["piece_genre"].numpy(), 2))  # fmt: skip
    path = save_checkpoint(tmp_path / "g.pt", res.model, skeleton=DWM23,
                           feature_config=FeatureConfig(), norm=res.norm, rig=res.rig)  # fmt: skip
    d = Dancer(load_checkpoint(path, reader="numpy"))
    fast, _ = d.generate(seqs[2].features, seed=3)
    slow, _ = Dancer(load_checkpoint(path), fast=False).generate(seqs[2].features, seed=3)
    np.testing.assert_allclose(slow, fast, rtol=1e-4, atol=1e-4)


@pytest.mark.parametrize(
    ("change", "message"),
    [({"band_weight": 1.0}, "band_weight"), ({"chunk": 4}, "longer than model.piece_length")],
)
def test_piece_training_refuses_pose_terms_and_short_chunks(change: dict, message: str) -> None:
    seqs = dwm_sequences(2)
    mc = ModelConfig(n_features=28, pose_dim=P, hidden=8, lookback=3, pieces=3, piece_length=4)
    cfg = tiny_train(velocity_weight=0.0, speed_weight=0.0, free_frames=0, **change)
    with pytest.raises(ConfigError, match=message):
        train_model(seqs[:1], seqs[1:], mc, cfg, DWM23, progress=False)


def test_a_piece_head_needs_an_lstm_and_no_other_sampling() -> None:
    with pytest.raises(ValueError, match="piece head"):
        ModelConfig(arch="cnn", pieces=4)
    with pytest.raises(ValueError, match="piece head"):
        ModelConfig(pieces=4, feedback_noise=0.1)


def test_the_piece_recipe_config_is_valid_for_piece_training() -> None:
    from livedance.train.config import load_config
    from livedance.train.loop import _check_piece_training

    run = load_config(Path(__file__).parents[1] / "configs" / "lstm-sa-sampling.toml")
    mc = run.model_config(28, P)
    assert mc.pieces == 512 and mc.piece_members == 8 and mc.feedback_noise == 0
    _check_piece_training(run.train, mc)  # no pose term on, chunks longer than a piece


def test_ground_data_puts_each_songs_lowest_foot_on_its_floor(dwm_dir) -> None:
    from livedance.data import load_dataset
    from livedance.features import FeatureConfig
    from livedance.model.ground import foot_heights
    from livedance.train.loop import grounded

    seqs = [s for s in load_dataset(str(dwm_dir), feature_config=FeatureConfig(), progress=False)
            if s.name in ("DANCE_C_4", "DANCE_W_31", "DANCE_T_5")]  # fmt: skip
    before = [np.median(foot_heights(DWM23, s.poses, s.root)) for s in seqs]
    after = grounded(seqs)
    for s, g in zip(seqs, after):
        h = foot_heights(DWM23, g.poses, g.root)
        assert h.min() >= -1e-5 and np.median(h) <= 0.03  # on its floor
        np.testing.assert_array_equal(g.root[:, [0, 2]], s.root[:, [0, 2]])  # travel untouched
        assert g.poses is s.poses  # the data is not copied, only the root's height changes
    assert max(abs(b) for b in before) > 0.03  # the capture's own floor wanders
    small = ModelConfig(n_features=28, pose_dim=P, hidden=8, lookback=3)
    res = train_model(dwm_sequences(2)[:1], dwm_sequences(2)[1:], small,
                      tiny_train(ground_data=True), DWM23, progress=False)  # fmt: skip
    assert all(math.isfinite(v) for v in res.history["train"])
