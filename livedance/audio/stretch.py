"""Music played faster or slower at the same pitch, as a DJ's tempo control plays it: libavfilter's
``atempo`` (WSOLA) through PyAV. The tempo clock's end-to-end check (``models/tempo_study.py``
measurement 6, ``tests/test_clock.py``) plays the data's waltzes through it and then through the
file feature extractor, the same path a microphone's music takes."""

from __future__ import annotations

from fractions import Fraction

import numpy as np

from livedance.errors import AudioError

MIN_SPEED, MAX_SPEED = 0.5, 2.0  # what one atempo filter takes


def tempo_changed(samples: np.ndarray, samplerate: int, speed: float) -> np.ndarray:
    """Mono float32 ``samples`` (n,) at ``samplerate`` played ``speed`` times as fast, pitch
    kept: float32 (about n / speed,). AudioError for a speed outside 0.5..2."""
    import av

    speed = float(speed)
    if not MIN_SPEED <= speed <= MAX_SPEED:
        raise AudioError(f"a tempo change of {speed:g} is outside {MIN_SPEED:g}..{MAX_SPEED:g}")
    x = np.ascontiguousarray(samples, dtype=np.float32).reshape(1, -1)
    graph = av.filter.Graph()
    src = graph.add_abuffer(sample_rate=int(samplerate), format="flt", layout="mono")
    tempo = graph.add("atempo", f"{speed:.6f}")
    fmt = graph.add("aformat", "sample_fmts=flt:channel_layouts=mono")
    sink = graph.add("abuffersink")
    src.link_to(tempo)
    tempo.link_to(fmt)
    fmt.link_to(sink)
    graph.configure()
    out: list[np.ndarray] = []

    def drain() -> None:
        while True:
            try:
                frame = graph.pull()
            except (av.error.BlockingIOError, av.error.EOFError):
                return
            out.append(frame.to_ndarray().reshape(-1))

    step = 4096
    for a in range(0, x.shape[1], step):
        frame = av.AudioFrame.from_ndarray(x[:, a : a + step], format="flt", layout="mono")
        frame.sample_rate = int(samplerate)
        frame.pts = a
        frame.time_base = Fraction(1, int(samplerate))
        graph.push(frame)
        drain()
    graph.push(None)
    drain()
    return np.concatenate(out).astype(np.float32) if out else np.zeros(0, np.float32)


__all__ = ["MAX_SPEED", "MIN_SPEED", "tempo_changed"]
