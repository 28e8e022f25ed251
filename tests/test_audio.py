"""Decoding files and the bad input a user can hand us."""

from __future__ import annotations

import numpy as np
import pytest
from helpers import music, run_cli, write_wav

from livedance.audio.decode import load_audio, probe_duration, to_float32
from livedance.errors import AudioError
from livedance.features import extract_file


def test_mp3_decodes_with_span(song):
    x, sr = load_audio(song, start=10.0, duration=2.5)
    assert sr == 44100 and x.shape == (110250, 2) and x.dtype == np.float32
    assert np.abs(x).max() > 0.05
    assert probe_duration(song) == pytest.approx(228.17, abs=0.1)


def test_wav_round_trip(tmp_path):
    y = music(1.0, 16000, 2)
    x, sr = load_audio(write_wav(tmp_path / "a.wav", y, 16000))
    assert sr == 16000 and x.shape == (16000, 2)
    np.testing.assert_allclose(x, y.clip(-1, 1), atol=1e-4)


def test_int_conversion():
    np.testing.assert_allclose(to_float32(np.array([-32768, 0, 16384], np.int16)), [-1, 0, 0.5])
    np.testing.assert_allclose(to_float32(np.array([0, 128, 255], np.uint8)), [-1, 0, 127 / 128])
    assert to_float32(np.array([np.nan, 3.0, -np.inf])).tolist() == [0.0, 1.0, 0.0]


def bad_files(tmp_path, song):
    (tmp_path / "empty.mp3").write_bytes(b"")
    (tmp_path / "text.wav").write_text("this is not audio\n" * 50)
    rng = np.random.default_rng(0)
    (tmp_path / "corrupt.mp3").write_bytes(rng.integers(0, 256, 50_000, dtype=np.uint8).tobytes())
    (tmp_path / "stub.mp3").write_bytes(song.read_bytes()[:300])
    write_wav(tmp_path / "short.wav", music(0.01, 22050), 22050)  # 10 ms < one 40 ms frame
    (tmp_path / "adir.wav").mkdir()
    return {
        "missing": (tmp_path / "nope.mp3", "does not exist"),
        "directory": (tmp_path / "adir.wav", "is a directory"),
        "empty": (tmp_path / "empty.mp3", "is empty"),
        "text named .wav": (tmp_path / "text.wav", "text.wav"),
        "corrupt mp3": (tmp_path / "corrupt.mp3", "corrupt.mp3"),
        "truncated mp3 stub": (tmp_path / "stub.mp3", "stub.mp3"),
        "shorter than one frame": (tmp_path / "short.wav", "shorter than one feature frame"),
    }


def test_bad_files_raise_audio_error(tmp_path, song):
    for label, (path, words) in bad_files(tmp_path, song).items():
        with pytest.raises(AudioError, match=words.replace(".", r"\.")):
            extract_file(path)
        assert label


def test_bad_files_on_the_cli_one_line_exit_2(tmp_path, song):
    for label, (path, words) in bad_files(tmp_path, song).items():
        r = run_cli("features", str(path))
        assert r.returncode == 2, label
        assert "Traceback" not in r.stderr, label
        lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
        assert len(lines) == 1 and lines[0].startswith("livedance: error:"), (label, r.stderr)
        assert words in lines[0], (label, lines[0])


def test_truncated_mp3_keeps_what_decodes(tmp_path, song):
    half = tmp_path / "half.mp3"
    data = song.read_bytes()
    half.write_bytes(data[: len(data) // 2])
    r = run_cli("features", str(half))
    assert r.returncode == 0, r.stderr
    frames = int(r.stdout.split(": ")[1].split(" frames")[0])
    assert abs(frames - 228.17 / 2 * 25) < 25 * 10  # about half the song (VBR: not exactly)


@pytest.mark.parametrize("span", [{}, {"start": 1.3, "duration": 2.2}])
def test_large_blocks_are_the_codec_frames_joined(tmp_path, song, span):
    from livedance.audio.decode import iter_audio_blocks, iter_large_blocks

    wav = write_wav(tmp_path / "a.wav", music(4.0, 44100, 2), 44100)  # int16 samples
    for path in (song, wav):
        kw = span or {"duration": 4.0}
        frames = [b for b, _ in iter_audio_blocks(path, **kw)]
        large = [b for b, _ in iter_large_blocks(path, **kw)]
        assert len(large) < len(frames) and all(b.dtype == np.float32 for b in large)
        assert all(len(b) >= 0.2 * 44100 for b in large[:-1])
        np.testing.assert_array_equal(np.concatenate(large), np.concatenate(frames))


def test_a_tempo_change_keeps_the_pitch_and_scales_the_length() -> None:
    from livedance.audio.stretch import tempo_changed

    sr = 22050
    t = np.arange(4 * sr) / sr
    tone = (0.5 * np.sin(2 * np.pi * 440.0 * t)).astype(np.float32)
    tone *= (np.sin(2 * np.pi * 2.0 * t) > 0).astype(np.float32)  # on and off, twice a second
    for speed in (0.8, 1.25):
        out = tempo_changed(tone, sr, speed)
        assert len(out) == pytest.approx(len(tone) / speed, rel=0.02)
        spec = np.abs(np.fft.rfft(out))
        assert np.fft.rfftfreq(len(out), 1 / sr)[np.argmax(spec)] == pytest.approx(440.0, abs=2.0)
        hop = sr // 100  # the loudness every 10 ms
        env = np.abs(out[: len(out) // hop * hop]).reshape(-1, hop).mean(axis=1)
        spec_env = np.abs(np.fft.rfft(env - env.mean(), 8 * len(env)))
        freq = np.fft.rfftfreq(8 * len(env), 0.01)[np.argmax(spec_env)]
        assert freq == pytest.approx(2.0 * speed, rel=0.1)  # on and off speed times as often
    with pytest.raises(AudioError, match="outside 0.5..2"):
        tempo_changed(tone, sr, 3.0)
