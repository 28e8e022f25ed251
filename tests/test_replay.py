"""Replay a file offline, the built-in demo, and their bad input."""

from __future__ import annotations

import hashlib

import av
import numpy as np
import pytest
from helpers import music, one_error_line, run_cli, write_wav

from livedance.audio.synth import synth_song
from livedance.errors import AudioError
from livedance.model import DEFAULT_MODEL
from livedance.model.dancer import load_dancer
from livedance.run.replay import replay_song
from livedance.sinks.posefile import load_poses


@pytest.fixture(scope="module")
def dancer():
    return load_dancer(DEFAULT_MODEL)


def test_replay_shared_song_counts_and_moves(song, dancer):
    rep = replay_song(song, dancer, start=20.0, duration=12.0, progress=False)
    pf = rep.poses
    assert pf.poses.shape == (12 * 25, 23, 3) and pf.root.shape == (300, 3)
    assert pf.audio_start == 20.0 and pf.fps == 25.0 and pf.skeleton == "dwm23"
    speed = np.linalg.norm(np.diff(pf.poses, axis=0), axis=-1).mean() * 25  # m/s per joint
    assert speed > 0.05, "the dancer should move"
    assert np.isfinite(pf.poses).all()


def test_replay_uses_the_live_step(song, dancer):
    """Offline replay equals stepping the live extractor's frames one by one, then the live
    path's grounding (model.ground: the floor, and a leg bent where a foot would go below it)."""
    from livedance.features import extract_file
    from livedance.model.ground import Grounder

    rep = replay_song(song, dancer, start=5.0, duration=4.0, progress=False)
    feats = extract_file(song, dancer.feature_config, start=5.0, duration=4.0)
    joints, root = Grounder(dancer.skeleton, dancer.fps).run(*dancer.generate(feats))
    np.testing.assert_allclose(rep.poses.poses, joints, atol=1e-4)
    np.testing.assert_allclose(rep.poses.root, root, atol=1e-4)


def digest(path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


@pytest.mark.slow
def test_replay_cli_files_and_same_seed(song, tmp_path):
    for suffix in (".npz", ".json", ".csv"):
        out = tmp_path / f"a{suffix}"
        r = run_cli("replay", str(song), "--duration", "6", "--out", str(out), "--quiet")
        assert r.returncode == 0, r.stderr
        assert "150 poses" in r.stdout
    pf = load_poses(tmp_path / "a.npz")
    assert pf.poses.shape == (150, 23, 3) and len(pf.joint_names) == 23
    assert load_poses(tmp_path / "a.json").poses.shape == (150, 23, 3)
    assert (tmp_path / "a.csv").read_text().count("\n") == 151
    r = run_cli(
        "replay",
        str(song),
        "--duration",
        "6",
        "--out",
        str(tmp_path / "b.npz"),
        "--quiet",
        "--seed",
        "0",
    )
    assert r.returncode == 0
    np.testing.assert_array_equal(load_poses(tmp_path / "b.npz").poses, pf.poses)
    assert digest(tmp_path / "b.npz") == digest(tmp_path / "a.npz")


def test_replay_video(song, tmp_path):
    out = tmp_path / "d.mp4"
    r = run_cli(
        "replay",
        str(song),
        "--start",
        "30",
        "--duration",
        "3",
        "--video",
        str(out),
        "--size",
        "320x180",
        "--quiet",
    )
    assert r.returncode == 0, r.stderr
    with av.open(str(out)) as c:
        kinds = sorted(s.type for s in c.streams)
        assert kinds == ["audio", "video"]
        frames = sum(1 for _ in c.decode(video=0))
    assert frames == 75


@pytest.mark.parametrize(
    "args,words",
    [
        (["--start", "500"], "beyond the end"),
        (["--start", "220", "--duration", "20"], "goes past the end"),
        (["--duration", "-1"], "must be positive"),
        (["--out", "x.txt"], "unknown pose file extension '.txt'"),
        (["--out", "/nonexistent-dir/x.npz"], "does not exist"),
        (["--out", "/proc/x.npz"], "cannot write"),
        (["--video", "x.avi"], "unknown video extension"),
    ],
)
def test_replay_bad_input(song, args, words, tmp_path):
    r = run_cli("replay", str(song), "--quiet", *args)
    assert words in one_error_line(r)
    assert not list(tmp_path.iterdir())


def test_replay_unreadable_song_and_too_short(tmp_path, dancer):
    bad = tmp_path / "bad.mp3"
    bad.write_text("hello")
    assert "bad.mp3" in one_error_line(run_cli("replay", str(bad), "--quiet"))
    short = write_wav(tmp_path / "short.wav", music(0.3, 22050), 22050)  # 7 frames < lookback 15
    with pytest.raises(AudioError, match="lookback"):
        replay_song(short, dancer, progress=False)
    r = run_cli("replay", str(short), "--quiet", "--out", str(tmp_path / "s.npz"))
    assert "lookback" in one_error_line(r)
    assert not (tmp_path / "s.npz").exists()


def test_synth_song_has_a_beat():
    from livedance.features import FeatureConfig, FeatureExtractor

    x = synth_song(12.0, bpm=120.0, rate=44100)
    assert x.shape == (12 * 44100, 2) and np.abs(x).max() <= 0.81
    ex = FeatureExtractor(FeatureConfig(), input_rate=44100)
    f = np.concatenate([ex.push(x), ex.flush()])
    assert f[-1, FeatureConfig().index("bpm")] * 100 == pytest.approx(120, rel=0.05)


@pytest.mark.slow
def test_demo_writes_video_and_poses(tmp_path):
    r = run_cli("demo", "--out-dir", str(tmp_path), "--seconds", "8", "--quiet")
    assert r.returncode == 0, r.stderr
    assert "demo.mp4" in r.stdout and "livedance live" in r.stdout
    pf = load_poses(tmp_path / "demo.npz")
    assert pf.poses.shape == (200, 23, 3)
    with av.open(str(tmp_path / "demo.mp4")) as c:
        assert sorted(s.type for s in c.streams) == ["audio", "video"]


def test_replay_equals_the_live_step_frame_by_frame(song, dancer):
    """The offline path (features in blocks, the model on its own thread, ``Dancer.run`` per
    piece) gives the poses that ``Dancer.step`` then ``Grounder.step`` give frame by frame, as
    live does (its grounding hook)."""
    from livedance.features import extract_file
    from livedance.model.ground import Grounder

    rep = replay_song(song, dancer, start=30.0, duration=6.0, seed=3, progress=False)
    feats = extract_file(song, dancer.feature_config, start=30.0, duration=6.0)
    dancer.reset(3)
    grounder = Grounder(dancer.skeleton, dancer.fps)
    stepped = [grounder.step(*dancer.step(f)) for f in feats]
    np.testing.assert_allclose(rep.poses.poses, np.stack([j for j, _ in stepped]), atol=1e-4)
    np.testing.assert_allclose(rep.poses.root, np.stack([r for _, r in stepped]), atol=1e-4)


@pytest.mark.slow
def test_replay_many_songs_keeps_going_past_a_bad_one(tmp_path):
    songs = tmp_path / "songs"
    songs.mkdir()
    for i in range(2):
        write_wav(songs / f"song{i}.wav", music(3.0, 22050, 2, seed=i), 22050)
    (songs / "broken.mp3").write_bytes(b"not audio at all")
    out = tmp_path / "out"
    out.mkdir()
    r = run_cli("replay", str(songs), "--out-dir", str(out), "--format", "json", "--jobs", "2",
                "--quiet")  # fmt: skip
    line = one_error_line(r)
    assert "1 of 3 songs failed" in line and "broken.mp3" in line
    assert sorted(p.name for p in out.iterdir()) == ["song0.json", "song1.json"]
    assert load_poses(out / "song1.json").poses.shape == (75, 23, 3)
    assert "replayed 2 of 3 songs" in r.stdout


@pytest.mark.parametrize(
    ("args", "words"),
    [
        (["{tmp}/nothing_here"], "does not exist"),
        (["{tmp}/empty_dir"], "holds no audio file"),
        (["{tmp}/a.wav", "{tmp}/a.wav", "--out", "x.npz"], "use --out-dir"),
        (["{tmp}/a.wav", "{tmp}/a.wav", "--out-dir", "{tmp}/missing"], "does not exist"),
        (["{tmp}/a.wav", "--videos"], "for several songs"),
    ],
)
def test_replay_batch_bad_input(tmp_path, args, words):
    (tmp_path / "empty_dir").mkdir()
    write_wav(tmp_path / "a.wav", music(2.0, 22050), 22050)
    r = run_cli("replay", *[a.format(tmp=tmp_path) for a in args], "--quiet")
    assert words in one_error_line(r)


def test_replay_video_takes_the_view_options(song, tmp_path):
    """replay --video draws as render does: camera, trail, floor, a transparent background."""
    from helpers import tiny_checkpoint

    model = tiny_checkpoint(tmp_path / "tiny.pt")
    out = tmp_path / "clip.mov"
    r = run_cli("replay", str(song), "--duration", "2", "--video", str(out), "--model",
                str(model), "--background", "transparent", "--camera", "side", "--no-trail",
                "--no-floor", "--size", "160x90", "--quiet")  # fmt: skip
    assert r.returncode == 0, r.stderr
    with av.open(str(out)) as c:
        frame = next(c.decode(video=0)).to_ndarray(format="rgba")
    alpha = frame[..., 3]
    assert alpha.min() == 0 and alpha.max() == 255  # see-through around an opaque dancer
    r = run_cli("replay", str(song), "--video", str(tmp_path / "x.mp4"), "--background",
                "transparent", "--model", str(model), "--quiet")  # fmt: skip
    assert ".mov" in one_error_line(r)


def test_replay_leaves_no_thread_behind(song, dancer, tmp_path):
    import threading

    def ours() -> list[str]:
        return [t.name for t in threading.enumerate() if t.name.startswith("livedance-")]

    replay_song(song, dancer, start=3.0, duration=2.0, progress=False)
    assert ours() == []
    bad = tmp_path / "bad.mp3"
    bad.write_bytes(b"\xff\xfb" + bytes(3000))  # an MP3 frame header, then nothing decodable
    with pytest.raises(AudioError):
        replay_song(bad, dancer, progress=False)
    assert ours() == []
