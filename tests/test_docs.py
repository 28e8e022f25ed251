"""The docs match what runs: OSC addresses, the receiver code in docs/osc.md, quoted figures."""

from __future__ import annotations

import re

import numpy as np
from helpers import REPO

from livedance.sinks.osc import DANCER_FIELDS, STATS_FIELDS, FrameEncoder
from livedance.skeleton import DWM23

OSC_MD = (REPO / "docs" / "osc.md").read_text()


def _sent_addresses() -> set[str]:
    from pythonosc.osc_packet import OscPacket

    enc = FrameEncoder(DWM23, 25.0, genres=("waltz",))
    dgrams = enc.frame(
        0, 0.0, np.zeros((23, 3)), np.zeros(3), (0, 120.0), (0, 0, 0, 120, 0), (1.0, 0, 0.5)
    )
    dgrams += [enc.meta(), enc.stats({n: 0 for n, _ in STATS_FIELDS})]
    return {m.message.address for d in dgrams for m in OscPacket(d).messages}


def test_every_address_sent_is_in_the_table():
    table = set(re.findall(r"^\| `(/livedance/[a-z/<>]+)`", OSC_MD, re.M))
    sent = {a if not a.startswith("/livedance/joint/") else "/livedance/joint/<name>"
            for a in _sent_addresses()}  # fmt: skip
    assert sent <= table, sent - table
    stats_row = next(ln for ln in OSC_MD.splitlines() if ln.startswith("| `/livedance/stats`"))
    assert " ".join(t for _, t in STATS_FIELDS) in stats_row
    dancer_row = next(ln for ln in OSC_MD.splitlines() if ln.startswith("| `/livedance/dancer`"))
    assert f"| `{' '.join(t for _, t in DANCER_FIELDS)}` |" in dancer_row


def test_the_blender_parser_reads_livedance_datagrams():
    block = re.search(r"## Receiving: Blender.*?```python\n(.*?)```", OSC_MD, re.S)[1]
    ns: dict = {}
    exec(compile(block, "docs/osc.md", "exec"), ns)
    joints = np.arange(69, dtype=np.float32).reshape(23, 3) / 10
    enc = FrameEncoder(DWM23, 25.0)
    got = dict(
        m for d in enc.frame(3, 0.12, joints, np.array([1, 0.9, 2])) for m in ns["messages"](d)
    )
    np.testing.assert_allclose(got["/livedance/pose"], joints.reshape(-1), rtol=1e-6)
    np.testing.assert_allclose(got["/livedance/root"], [1, 0.9, 2], rtol=1e-6)
    assert len([a for a in got if a.startswith("/livedance/joint/")]) == 23


def test_latency_figures_are_the_benchmarks():
    bench = (REPO / "benchmarks" / "README.md").read_text()
    row = re.search(r"latency p50 / p99 / max \(ms\) \| ([\d.]+) / ([\d.]+) / ([\d.]+)", bench)
    p50, p99, mx = row.groups()
    assert f"latency p50 {p50} ms, p99 {p99} ms, max {mx} ms" in OSC_MD
    readme = (REPO / "README.md").read_text()
    assert f"latency p99 {float(p99):.1f} ms" in readme


def test_no_stale_claims():
    readme = (REPO / "README.md").read_text()
    for text in (readme, OSC_MD):
        assert "one bundle per frame" not in text and "one\nbundle per pose frame" not in text
    assert "`/livedance/meta` once" not in readme


def test_the_python_receiver_reads_livedance_datagrams(capsys):
    """docs/osc.md's python-osc receiver, its server line left out, fed real datagrams through
    its dispatcher: the meta, the genre names, a frame with a beat and what the dancer follows."""
    block = re.search(r"## Receiving: Python.*?```python\n(.*?)```", OSC_MD, re.S)[1]
    setup, serve = block.rsplit("\n", 2)[0], block.rsplit("\n", 2)[1]
    assert serve.startswith("BlockingOSCUDPServer(") and serve.endswith(".serve_forever()")
    ns: dict = {}
    exec(compile(setup, "docs/osc.md", "exec"), ns)
    enc = FrameEncoder(DWM23, 25.0, genres=("cha-cha", "rumba", "tango", "waltz"))
    joints = np.arange(69, dtype=np.float32).reshape(23, 3)
    dgrams = [enc.meta()] + enc.frame(
        0, 0.0, joints, np.zeros(3), (4, 88.0), (0, 0, 0, 88, 1), (0.806, 3, 0.625)
    )
    for data in dgrams:
        ns["d"].call_handlers_for_packet(data, ("127.0.0.1", 9000))
    out = capsys.readouterr().out.splitlines()
    assert out[0] == "dwm23: 23 joints in 3D (m), 25.0 fps"
    assert "hears waltz (0.62), dances at 0.81x the training tempo" in out
    assert "beat 4 at 88 bpm" in out and "head (0.0, 1.0, 2.0)" in out
