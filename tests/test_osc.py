"""OSC output: target parsing, datagram layout and size, real UDP sends, a third-party receiver."""

from __future__ import annotations

import shutil
import socket
import subprocess
import time

import numpy as np
import pytest
from helpers import REPO, free_udp_port
from pythonosc.osc_bundle import OscBundle
from pythonosc.parsing import osc_types

from livedance.errors import DeviceError
from livedance.sinks.osc import (
    MAX_DATAGRAM,
    STATS_FIELDS,
    FrameEncoder,
    OscSender,
    OscTarget,
    pack_bundles,
    parse_target,
)
from livedance.skeleton import COCO18, DWM23


def messages(datagram: bytes) -> list[tuple[str, str, list]]:
    """(address, type tags, arguments) of every message of a bundle, via python-osc's parser."""
    out = []
    for msg in OscBundle(datagram):
        tags, _ = osc_types.get_string(msg.dgram, len(osc_types.write_string(msg.address)))
        out.append((msg.address, tags[1:], list(msg.params)))
    return out


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        ("127.0.0.1:9000", OscTarget("127.0.0.1", 9000)),
        ("localhost:1", OscTarget("localhost", 1)),
        (":57120", OscTarget("127.0.0.1", 57120)),
        ("[::1]:10000", OscTarget("::1", 10000)),
        (" studio.local:65535 ", OscTarget("studio.local", 65535)),
    ],
)
def test_parse_target(text: str, expected: OscTarget) -> None:
    assert parse_target(text) == expected


@pytest.mark.parametrize(
    ("text", "words"),
    [
        ("127.0.0.1", "HOST:PORT"),
        ("127.0.0.1:0", "outside the range 1..65535"),
        ("127.0.0.1:70000", "outside the range 1..65535"),
        ("127.0.0.1:-5", "outside the range 1..65535"),
        ("host:osc", "not a number"),
    ],
)
def test_parse_target_errors(text: str, words: str) -> None:
    with pytest.raises(DeviceError, match=words):
        parse_target(text)


def test_str_of_target_round_trips() -> None:
    for t in (OscTarget("127.0.0.1", 9000), OscTarget("::1", 9000)):
        assert parse_target(str(t)) == t


@pytest.mark.parametrize(
    ("target", "words"),
    [
        (OscTarget("no-such-host.invalid", 9000), "cannot resolve host 'no-such-host.invalid'"),
        (OscTarget("255.255.255.255", 9000), "broadcast address: pass --broadcast"),
    ],
)
def test_sender_refuses_targets_it_cannot_use(target: OscTarget, words: str) -> None:
    with pytest.raises(DeviceError, match=words):
        OscSender([target], DWM23, 25.0)


def test_broadcast_is_opt_in() -> None:
    with OscSender([OscTarget("255.255.255.255", free_udp_port())], DWM23, 25.0, broadcast=True):
        pass


@pytest.mark.parametrize("skeleton", [DWM23, COCO18])
def test_frame_layout_types_and_size(skeleton) -> None:
    enc = FrameEncoder(skeleton, 25.0)
    rng = np.random.default_rng(0)
    joints = rng.normal(size=(skeleton.n_joints, skeleton.dim)).astype(np.float32)
    root = np.array([0.5, 0.0, -1.25], np.float32) if skeleton.has_root else None
    dgrams = enc.frame(7, 0.28, joints, root, beat=(3, 121.5))
    assert all(len(d) <= MAX_DATAGRAM for d in dgrams)
    msgs = [m for d in dgrams for m in messages(d)]
    by_addr = {a: (t, v) for a, t, v in msgs}
    assert msgs[0][0] == "/livedance/frame"  # the first datagram names the frame
    assert by_addr["/livedance/frame"][0] == "if"
    assert by_addr["/livedance/frame"][1][0] == 7
    assert by_addr["/livedance/frame"][1][1] == pytest.approx(0.28)
    assert by_addr["/livedance/beat"] == ("if", [3, 121.5])
    tags, flat = by_addr["/livedance/pose"]
    assert tags == "f" * skeleton.pose_dim
    np.testing.assert_array_equal(np.array(flat, np.float32), joints.reshape(-1))
    for j, name in enumerate(skeleton.joint_names):
        tags, xyz = by_addr[f"/livedance/joint/{name}"]
        assert tags == "f" * skeleton.dim
        np.testing.assert_array_equal(np.array(xyz, np.float32), joints[j])
    if root is not None:
        np.testing.assert_array_equal(np.array(by_addr["/livedance/root"][1], np.float32), root)
    else:
        assert "/livedance/root" not in by_addr
    # No strings on the pose stream, and each message appears exactly once.
    assert all("s" not in t for _, t, _ in msgs)
    assert len(msgs) == len(by_addr) == 3 + (root is not None) + skeleton.n_joints


def test_frames_without_beat_have_no_beat_message() -> None:
    enc = FrameEncoder(DWM23, 25.0)
    msgs = [m for d in enc.frame(0, 0.0, np.zeros((23, 3))) for m in messages(d)]
    assert "/livedance/beat" not in [a for a, _, _ in msgs]


def test_wrong_pose_shape_is_refused() -> None:
    with pytest.raises(ValueError, match="does not fit skeleton dwm23"):
        FrameEncoder(DWM23, 25.0).frame(0, 0.0, np.zeros((18, 2)))


@pytest.mark.parametrize(
    ("sizes", "limit", "expected"),
    [
        ([100, 100, 100], 1472, [3]),
        ([700, 700, 700], 1472, [2, 1]),
        ([40] * 40, 500, [11, 11, 11, 7]),
    ],
)
def test_pack_bundles_splits_in_order(sizes, limit, expected) -> None:
    msgs = [
        osc_types.write_string(f"/m{i:02d}")
        + osc_types.write_string(",b")
        + osc_types.write_blob(b"x" * (s - 16))
        for i, s in enumerate(sizes)
    ]
    dgrams = pack_bundles(msgs, limit)
    assert [len(list(OscBundle(d))) for d in dgrams] == expected
    assert all(len(d) <= limit for d in dgrams)
    assert [m.address for d in dgrams for m in OscBundle(d)] == [
        f"/m{i:02d}" for i in range(len(sizes))
    ]


def test_pack_bundles_refuses_a_message_too_big() -> None:
    with pytest.raises(ValueError, match="exceeds 100 bytes"):
        pack_bundles([b"\0" * 100], 100)


def test_meta_and_stats() -> None:
    enc = FrameEncoder(DWM23, 25.0)
    [(addr, tags, args)] = messages(enc.meta())
    assert addr == "/livedance/meta"
    assert tags == "siisif" + "s" * 23
    assert args[:6] == ["dwm23", 23, 3, "m", 1, 25.0]
    assert args[6:] == list(DWM23.joint_names)
    values = {name: i + 1 for i, (name, _) in enumerate(STATS_FIELDS)}
    [(addr, tags, args)] = messages(enc.stats(values))
    assert addr == "/livedance/stats"
    assert tags == "".join(t for _, t in STATS_FIELDS) and "s" not in tags
    assert args == [i + 1 for i in range(len(STATS_FIELDS))]


def test_sender_delivers_to_every_target() -> None:
    receivers = []
    for _ in range(2):
        r = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        r.bind(("127.0.0.1", 0))
        r.settimeout(2.0)
        receivers.append(r)
    targets = [OscTarget("127.0.0.1", r.getsockname()[1]) for r in receivers]
    with OscSender(targets, DWM23, 25.0) as sender:
        sender.send_meta()
        sender.send_frame(0, 0.0, np.ones((23, 3)), np.zeros(3))
    for r in receivers:
        got = [r.recv(65536) for _ in range(3)]  # meta + a frame split in two datagrams
        assert messages(got[0])[0][0] == "/livedance/meta"
        assert messages(got[1])[0][2] == [0, 0.0]
        r.close()
    assert sender.errors == 0 and sender.datagrams == 6


def test_dancer_message_and_the_genre_names_with_the_meta() -> None:
    """/livedance/dancer (f i f) after /livedance/audio on every frame it is set for, only finite
    numbers; /livedance/genres in the meta's datagram, where the encoder has genres."""
    enc = FrameEncoder(DWM23, 25.0, genres=("cha-cha", "rumba", "tango", "waltz"))
    audio = (-18.5, 2.25, 0.5, 117.0, 0.3)
    msgs = [m for d in enc.frame(3, 0.12, np.zeros((23, 3)), np.zeros(3), None, audio,
                                 (0.806, 3, 0.625)) for m in messages(d)]  # fmt: skip
    assert [m[0] for m in msgs[:3]] == ["/livedance/frame", "/livedance/audio", "/livedance/dancer"]
    assert msgs[2][1] == "fif" and msgs[2][2] == [pytest.approx(0.806), 3, 0.625]
    [(_, _, v)] = [m for d in enc.frame(4, 0.16, np.zeros((23, 3)), dancer=(float("nan"), -1,
                   float("inf"))) for m in messages(d) if m[0] == "/livedance/dancer"]  # fmt: skip
    assert v == [1.0, -1, 0.0]  # never NaN: the training tempo, no genre
    meta, genres = messages(enc.meta())
    assert meta[0] == "/livedance/meta" and meta[2][6:] == list(DWM23.joint_names)
    assert genres == ("/livedance/genres", "ssss", ["cha-cha", "rumba", "tango", "waltz"])
    plain = FrameEncoder(DWM23, 25.0)  # no genres: the meta alone, no dancer message unless set
    assert [m[0] for m in messages(plain.meta())] == ["/livedance/meta"]
    assert "/livedance/dancer" not in [a for d in plain.frame(0, 0.0, np.zeros((23, 3)))
                                       for a, _, _ in messages(d)]  # fmt: skip


def test_send_errors_are_counted_not_raised() -> None:
    # Nobody listens on this port: the kernel answers "connection refused" to the next send.
    with OscSender([OscTarget("127.0.0.1", free_udp_port())], DWM23, 25.0) as sender:
        for i in range(20):
            sender.send_frame(i, i / 25, np.zeros((23, 3)))
            time.sleep(0.002)
    assert sender.errors > 0
    assert "refused" in sender.last_error.lower()


@pytest.mark.skipif(shutil.which("oscdump") is None, reason="oscdump (liblo-tools) not installed")
def test_oscdump_reads_the_stream(tmp_path) -> None:
    port = free_udp_port()
    with open(tmp_path / "dump.txt", "w") as f:  # a file, not a pipe: oscdump never blocks
        dump = subprocess.Popen(["oscdump", "-L", str(port)], stdout=f)
    try:
        time.sleep(0.3)
        joints = np.arange(69, dtype=np.float32).reshape(23, 3) / 10
        genres = ("cha-cha", "rumba", "tango", "waltz")
        with OscSender([OscTarget("127.0.0.1", port)], DWM23, 25.0, genres=genres) as sender:
            sender.send_meta()
            sender.dancer = (0.806, 3, 0.625)
            for i in range(5):
                sender.send_frame(
                    i, i / 25, joints, np.zeros(3), beat=(i, 120.0) if i == 2 else None
                )
            time.sleep(0.3)
    finally:
        dump.terminate()
        dump.wait(timeout=5)
    out = (tmp_path / "dump.txt").read_text()
    lines = [line.split() for line in out.splitlines()]
    # oscdump prints: <timetag> <address> <types> <args...>
    meta = [ln for ln in lines if ln[1] == "/livedance/meta"]
    assert meta[0][2] == "siisif" + "s" * 23 and meta[0][3] == '"dwm23"'
    frames = [ln for ln in lines if ln[1] == "/livedance/frame"]
    assert [int(ln[3]) for ln in frames] == [0, 1, 2, 3, 4]
    assert all(ln[2] == "if" for ln in frames)
    poses = [ln for ln in lines if ln[1] == "/livedance/pose"]
    assert len(poses) == 5 and all(ln[2] == "f" * 69 and len(ln) == 3 + 69 for ln in poses)
    assert float(poses[0][3 + 68]) == pytest.approx(6.8)
    joints_seen = {ln[1] for ln in lines if ln[1].startswith("/livedance/joint/")}
    assert joints_seen == {f"/livedance/joint/{n}" for n in DWM23.joint_names}
    assert [ln[2:] for ln in lines if ln[1] == "/livedance/beat"] == [["if", "2", "120.000000"]]
    assert [ln[2:] for ln in lines if ln[1] == "/livedance/genres"] == [
        ["ssss", '"cha-cha"', '"rumba"', '"tango"', '"waltz"']
    ]
    dancer = [ln[2:] for ln in lines if ln[1] == "/livedance/dancer"]
    assert dancer == [["fif", "0.806000", "3", "0.625000"]] * 5


# -- a stream receivers can rely on ----------------------------------------------------------


def test_stats_carry_only_finite_numbers() -> None:
    from livedance.sinks.osc import NOT_MEASURED

    enc = FrameEncoder(DWM23, 25.0)
    values = {name: (float("nan") if t == "f" else 3) for name, t in STATS_FIELDS}
    values["fps"] = 25.0
    [(_, tags, args)] = messages(enc.stats(values))
    floats = [a for a, t in zip(args, tags) if t == "f"]
    assert all(np.isfinite(floats)) and floats.count(NOT_MEASURED) == len(floats) - 1
    assert args[[n for n, _ in STATS_FIELDS].index("fps")] == 25.0


def test_audio_message_and_the_tracked_tempo_on_the_beat() -> None:
    from livedance.sinks.osc import AUDIO_FIELDS

    rx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    rx.bind(("127.0.0.1", 0))
    rx.settimeout(2.0)
    with OscSender([OscTarget("127.0.0.1", rx.getsockname()[1])], DWM23, 25.0) as sender:
        sender.audio = (-18.5, 2.25, 0.5, 117.0, 0.3)
        sender.send_frame(7, 0.28, np.zeros((23, 3)), np.zeros(3), beat=(3, 175.5))
        got = [m for _ in range(2) for m in messages(rx.recv(65536))]
        sender.send_stats({name: 1 for name, _ in STATS_FIELDS})
        late = [m for _ in range(2) for m in messages(rx.recv(65536))]
    rx.close()
    assert [m[0] for m in got[:3]] == ["/livedance/frame", "/livedance/audio", "/livedance/beat"]
    assert got[1][1] == "f" * len(AUDIO_FIELDS) and got[1][2] == pytest.approx(sender.audio)
    assert got[2][2] == [3, 117.0]  # the raw 175.5 (a 3:2 error) is not what receivers get
    # the stats come with the meta: a receiver started late learns the joints within a second
    assert [m[0] for m in late] == ["/livedance/stats", "/livedance/meta"]
    assert late[1][2][6:] == list(DWM23.joint_names)


@pytest.mark.slow
def test_a_receiver_started_late_learns_the_joints(tmp_path) -> None:
    """``play --silent``: the meta comes again every second (a receiver that starts late learns
    the joints within a second), /livedance/audio on every frame, no NaN in the stats."""
    from helpers import UdpCollector, music, run_cli, write_wav

    wav = write_wav(tmp_path / "m.wav", music(5, 22050), 22050)
    rx = UdpCollector()
    try:
        r = run_cli("play", str(wav), "--silent", "--headless", "--quiet", "--osc",
                    f"127.0.0.1:{rx.port}", "--model", str(REPO / "models" / "lstm-sa-dwm23.pt"),
                    timeout=60)  # fmt: skip
    finally:
        rx.close()
    assert r.returncode == 0, r.stderr
    order = [(a, args) for _, a, args in rx.messages()]
    frame = -1
    metas_after = []  # the frame index each meta followed
    for address, args in order:
        if address == "/livedance/frame":
            frame = args[0]
        elif address == "/livedance/meta":
            assert args[6:] == list(DWM23.joint_names)
            metas_after.append(frame)
    # one at the start, then one a second: a receiver joining at any time waits at most 1 s
    assert metas_after[0] == -1 and len(metas_after) >= 5
    assert max(np.diff(metas_after[1:])) <= 25
    frames = rx.frames()
    assert len(rx.messages("/livedance/audio")) == len(frames) > 100
    for _, _, args in rx.messages("/livedance/stats"):
        assert all(np.isfinite(args))


def test_osc_rate_interpolates_between_poses() -> None:
    """--osc-rate 100: about 100 frames a second, each between the last two poses."""
    rx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    rx.bind(("127.0.0.1", 0))
    rx.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)
    with OscSender([OscTarget("127.0.0.1", rx.getsockname()[1])], DWM23, 25.0, rate=100.0) as s:
        s.dancer = (0.806, 3, 0.625)  # what the dancer follows goes out with every tick too
        for k in range(13):  # 0.5 s of poses whose every coordinate is the frame index
            s.send_frame(k, k / 25, np.full((23, 3), float(k)), np.zeros(3),
                         beat=(0, 120.0) if k == 5 else None)  # fmt: skip
            time.sleep(0.04)
    rx.settimeout(0.2)
    got = []
    try:
        while True:
            got += messages(rx.recv(65536))
    except TimeoutError:
        pass
    rx.close()
    poses = [m[2] for m in got if m[0] == "/livedance/pose"]
    assert 35 <= len(poses) <= 60  # ~100 Hz for ~0.52 s (not 13)
    values = np.array([p[0] for p in poses])
    assert np.all(np.diff(values) >= -1e-6) and len(set(np.round(values, 3))) > 20  # in between
    assert len([m for m in got if m[0] == "/livedance/beat"]) == 1  # a beat goes out once
    dancer = [m[2] for m in got if m[0] == "/livedance/dancer"]
    assert len(dancer) == len(poses) and dancer[0] == [pytest.approx(0.806), 3, 0.625]
    with pytest.raises(DeviceError, match="OSC rate 0 Hz"):
        OscSender([OscTarget("127.0.0.1", 9)], DWM23, 25.0, rate=0)


def test_meta_on_request_through_the_control_port() -> None:
    """/livedance/control/meta: the next frame boundary sends the meta again."""
    from pythonosc.osc_message_builder import OscMessageBuilder

    from livedance.run.control import META, Controls

    rx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    rx.bind(("127.0.0.1", 0))
    rx.settimeout(2.0)
    controls = Controls()
    with OscSender([OscTarget("127.0.0.1", rx.getsockname()[1])], DWM23, 25.0) as sender:
        controls.on_meta = sender.send_meta
        controls.handle(OscMessageBuilder(META).build().dgram)
        controls.apply(object())  # what the model thread does before its next step
        [(addr, _, args)] = messages(rx.recv(65536))
        controls.apply(object())  # asked once, sent once
    rx.close()
    assert addr == "/livedance/meta" and args[6:] == list(DWM23.joint_names)
    assert sender.datagrams == 1 and controls.counts.applied == 1
    bad = OscMessageBuilder(META)
    bad.add_arg(1)
    controls.handle(bad.build().dgram)
    assert controls.counts.bad == 1
