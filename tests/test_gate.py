"""Rest in silence (run.gate): the dancer settles when the music stops and dances when it
returns, measured on a real song through the shipped model and through ``play``."""

from __future__ import annotations

import math

import numpy as np
import pytest
from helpers import UdpCollector, run_cli, write_wav

from livedance.cli.options import DEFAULT_GATE_DB
from livedance.model import DEFAULT_MODEL
from livedance.run.gate import CLOSE_EASE_S, CLOSE_HOLD_S, OPEN_EASE_S, Gate, smoothstep
from livedance.run.gate import DEFAULT_GATE_DB as GATE_DB
from livedance.run.hooks import PoseChain

FPS = 25.0
# the shipped default, the sampling LSTM-SA, at its default temperature
MODEL = DEFAULT_MODEL
# the seeds its dance is judged over where a check reads the speed of a second or two: a sampled
# dance varies from second to second as a real one does (one second of the real dances in four
# is below 0.7x of the 8 s before it), so one seed's second would pass or fail by its draws
SEEDS = (0, 1, 2, 3, 4)


def test_the_cli_default_is_the_gates():
    assert DEFAULT_GATE_DB == GATE_DB


def test_smoothstep_starts_and_ends_at_rest():
    assert smoothstep(0) == 0 and smoothstep(1) == 1 and smoothstep(0.5) == 0.5
    eps = 1e-4
    assert smoothstep(eps) / eps < 1e-3 and (1 - smoothstep(1 - eps)) / eps < 1e-3


def test_gate_opens_and_closes_on_the_level():
    g = Gate(FPS, level_index=0, threshold_db=-50)
    pose = np.zeros((3, 3), np.float32)
    loud, quiet = np.array([-1.0]), np.array([-4.0])  # log10 RMS: -20 dBFS, -80 dBFS
    g(0, loud, pose, None)
    assert g.open and g.level_db == pytest.approx(-20)
    for k in range(math.ceil(CLOSE_HOLD_S * FPS) - 1):
        g(k, quiet, pose, None)
    assert g.open  # a short pause does not stop the dance
    g(99, quiet, pose, None)
    assert not g.open and "closing" in g.status()
    g(100, loud, pose, None)
    assert not g.open  # one loud frame is a click, not music
    g(101, loud, pose, None)
    assert g.open


def _speeds(world: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Mean joint speed per frame (m/s) and each joint's step per frame (m)."""
    step = np.linalg.norm(np.diff(world, axis=0), axis=2)  # (T-1, J)
    return step.mean(axis=1) * FPS, step


def _check_rest_and_return(world, silence_at: float, music_at: float) -> float:
    """Checks one stream's rest in the silence and its ease in and out; returns its mean joint
    speed in the second from 1 s after the music's return over its speed while dancing before
    (the callers check that it dances again, over seeds)."""
    mean, step = _speeds(world)
    t = np.arange(1, len(world)) / FPS
    dancing = mean[(t > 2.0) & (t < silence_at)].mean()
    assert dancing > 0.3  # the model dances to the song
    # within 2 s of silence the mean joint speed is below 0.1 m/s, and stays there
    rest = (t >= silence_at + 2.0) & (t < music_at)
    assert rest.any() and mean[rest].max() < 0.1, mean[rest].max()
    back = (t >= music_at + 1.0) & (t < music_at + 2.0)
    # no jump: while the gate eases, no joint moves further in a frame than while dancing (the
    # ease begins CLOSE_HOLD_S into the silence: until then the gate is open and the pose is the
    # dance's own, which may make its fastest move there as anywhere)
    closing = (t > silence_at + CLOSE_HOLD_S) & (t < silence_at + CLOSE_HOLD_S + CLOSE_EASE_S + 0.2)
    opening = (t > music_at) & (t < music_at + OPEN_EASE_S + 0.2)
    dance_steps = step[(t > 2.0) & (t < silence_at)]
    assert step[closing | opening].max() <= 1.25 * dance_steps.max()
    return float(mean[back].mean() / dancing)


def _dances_again(returns: list[float]) -> None:
    """Within 1 s of the music's return it dances at its dancing speed again: on average over
    the seeds, at least 0.7x of it."""
    assert np.mean(returns) > 0.7, returns


def _sessions(audio: np.ndarray, rate: int, gate_db: float | None, block: int | None = None,
              genre: str | None = None):  # fmt: skip
    """The shipped model through the session's frame hooks on the features of ``audio`` (pushed
    whole, or in blocks of ``block`` samples), once per seed in ``SEEDS``, with ``genre`` set by
    hand (``Dancer.fixed_genre``): yields (world joints (T, J, 3), the chain)."""
    from livedance.features import FeatureExtractor
    from livedance.model.dancer import load_dancer
    from livedance.run.hooks import build_hooks
    from livedance.run.session import SessionOptions

    dancer = load_dancer(MODEL)
    dancer.fixed_genre = genre
    ex = FeatureExtractor(dancer.feature_config, input_rate=rate)
    step = len(audio) if block is None else block
    feats = np.concatenate([ex.push(audio[i : i + step]) for i in range(0, len(audio), step)])
    for seed in SEEDS:
        dancer.reset(seed)
        chain = PoseChain(dancer, build_hooks(SessionOptions(gate_db=gate_db), dancer, []))
        world = []
        for k, f in enumerate(feats):
            joints, root, _ = chain(k, f)
            world.append(joints + root)
        yield np.array(world), chain


@pytest.mark.parametrize("genre", [None, "C"])
def test_rest_in_silence_with_the_shipped_model(song, genre):
    """Real music, 4 s of silence, real music again: the frame hooks as the session runs them;
    also with the song's genre (a cha-cha) set by hand, as ``--genre cha-cha``."""
    from livedance.audio.decode import load_audio

    a, rate = load_audio(song, start=40, duration=8)
    b, _ = load_audio(song, start=48, duration=5)
    audio = np.concatenate([a, np.zeros((4 * rate, a.shape[1]), np.float32), b])
    returns = []
    for world, chain in _sessions(audio, rate, GATE_DB, block=4096, genre=genre):
        returns.append(_check_rest_and_return(world, silence_at=8.0, music_at=12.0))
        # at rest the model pauses: from the gate's full rest (closed 0.5 s after the silence
        # began, then 1 s of easing) until the music returns, about 2.5 s of the 4
        assert 2.2 * FPS <= chain.idle_frames <= 2.6 * FPS, chain.idle_frames
    _dances_again(returns)


def test_the_model_at_rest_keeps_its_state_in_the_music():
    """The silence does not enter the model: the first frames after it step the model exactly as
    if the silence had been cut out of the song."""

    class Recorder:
        def __init__(self):
            self.seen = []

        def step(self, f):
            self.seen.append(float(f[0]))
            return np.zeros((2, 3), np.float32), np.zeros(3, np.float32)

    level = 0  # feature 0 is log_rms here: -20 dBFS loud, -100 dBFS silent
    loud, quiet = np.array([-1.0], np.float32), np.array([-5.0], np.float32)
    rec = Recorder()
    chain = PoseChain(rec, [Gate(FPS, level_index=level, threshold_db=-50)])
    frames = [loud] * 10 + [quiet] * 100 + [loud * 0.5] * 5
    for k, f in enumerate(frames):
        chain(k, f)
    rests = math.ceil(CLOSE_HOLD_S * FPS) + math.ceil(CLOSE_EASE_S * FPS)
    assert chain.idle_frames == 100 - rests + 1
    assert rec.seen[-5:] == [-0.5] * 5  # every frame of the returning music reached the model
    assert len(rec.seen) == len(frames) - chain.idle_frames


class _Recording:
    """A dancer that records the frames it steps (their index, given by the caller) and the pose
    the network gives for each, and passes ``snapshot`` and ``restore`` on."""

    def __init__(self, dancer):
        self.dancer, self.frame, self.stepped, self.poses = dancer, 0, [], []
        self.snapshot, self.restore = dancer.snapshot, dancer.restore

    def step(self, f):
        out = self.dancer.step(f)
        self.stepped.append(self.frame)
        self.poses.append(self.dancer.state.prev.copy())  # the network's (normalised) pose
        return out


def test_the_silence_leaves_no_trace_in_the_model(song):
    """At rest the model goes back to its state before the silence: after the music returns it
    dances, bit for bit, what it dances on the song with the silence cut out."""
    from livedance.audio.decode import load_audio
    from livedance.features import FeatureExtractor
    from livedance.model.dancer import load_dancer
    from livedance.run.hooks import build_hooks
    from livedance.run.session import SessionOptions

    a, rate = load_audio(song, start=40, duration=6)
    b, _ = load_audio(song, start=46, duration=4)
    audio = np.concatenate([a, np.zeros((4 * rate, a.shape[1]), np.float32), b])
    dancer = load_dancer(MODEL)
    feats = FeatureExtractor(dancer.feature_config, input_rate=rate).push(audio)
    dancer.reset(3)
    rec = _Recording(dancer)
    chain = PoseChain(rec, build_hooks(SessionOptions(gate_db=GATE_DB), dancer, []))
    snapped_at = restored_at = None
    for k, f in enumerate(feats):
        rec.frame = k
        chain(k, f)
        if snapped_at is None and chain._before_silence is not None:
            snapped_at = len(rec.stepped) - 1  # the first quiet frame was stepped after it
        if restored_at is None and chain.restored:
            restored_at = len(rec.stepped)
    assert chain.restored == 1 and chain.idle_frames > 0
    assert snapped_at is not None and restored_at is not None
    first_quiet = rec.stepped[snapped_at]
    assert 5.9 * FPS < first_quiet < 6.3 * FPS  # the silence begins after 6 s
    kept = rec.stepped[:snapped_at] + rec.stepped[restored_at:]  # the frames the model kept
    for frames, same in ((kept, True), (rec.stepped, False)):  # the silence cut out, or not
        dancer.reset(3)
        ref = []
        for k in frames:
            dancer.step(feats[k])
            ref.append(dancer.state.prev.copy())
        got = rec.poses[:snapped_at] + rec.poses[restored_at:]
        ref = ref[:snapped_at] + ref[len(frames) - len(got) + snapped_at :]
        assert np.array_equal(np.stack(got), np.stack(ref)) is same
    snap = dancer.snapshot()  # a reset between the snapshot and the rest: the new stream stays
    dancer.step(feats[0])
    dancer.reset(4)
    fresh = dancer.snapshot()[1]
    dancer.restore(snap)
    assert np.array_equal(dancer.state.prev, fresh[0].prev) and dancer.state.piece[0] == -1


def test_gate_off_keeps_dancing_in_silence(song):
    from livedance.audio.decode import load_audio

    a, rate = load_audio(song, start=40, duration=3)
    audio = np.concatenate([a, np.zeros((4 * rate, a.shape[1]), np.float32)])
    last = []
    for world, chain in _sessions(audio, rate, None):
        assert chain.idle_frames == 0
        mean, _ = _speeds(world)
        last.append(float(mean[-25:].mean()))
    assert np.mean(last) > 0.2, last  # without the gate the model dances on in silence


@pytest.mark.slow
def test_play_rests_in_silence_through_the_session(tmp_path, song):
    """``play --silent`` of music, silence, music: what reaches OSC rests and dances again."""
    from livedance.audio.decode import load_audio

    a, rate = load_audio(song, start=40, duration=5)
    b, _ = load_audio(song, start=45, duration=3)
    wav = write_wav(tmp_path / "pause.wav", np.concatenate(
        [a, np.zeros((int(3.5 * rate), a.shape[1]), np.float32), b]), rate)  # fmt: skip
    returns = []
    for seed in SEEDS[:3]:
        rx = UdpCollector()
        try:
            r = run_cli("play", str(wav), "--silent", "--headless", "--quiet", "--model",
                        str(MODEL), "--seed", str(seed), "--osc", f"127.0.0.1:{rx.port}",
                        timeout=60)  # fmt: skip
        finally:
            rx.close()
        assert r.returncode == 0, r.stderr
        poses = np.array([m[2] for m in rx.messages("/livedance/pose")], np.float32)
        roots = np.array([m[2] for m in rx.messages("/livedance/root")], np.float32)
        assert len(poses) == len(roots) >= int(11.5 * FPS) - 2
        world = poses.reshape(len(poses), -1, 3) + roots[:, None, :]
        returns.append(_check_rest_and_return(world, silence_at=5.0, music_at=8.5))
        levels = [m[2][0] for m in rx.messages("/livedance/audio")]
        assert min(levels[int(6 * FPS) : int(8 * FPS)]) < -100 < max(levels[: int(5 * FPS)])
    _dances_again(returns)
