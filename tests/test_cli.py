"""The command line: help, small commands, errors as one line with exit code 2."""

from __future__ import annotations

import shutil

import pytest
from helpers import one_error_line, run_cli


def test_help_lists_commands():
    r = run_cli("--help")
    assert r.returncode == 0
    for cmd in ("devices", "features", "skeleton", "dataset"):
        assert cmd in r.stdout


def test_skeleton_command():
    r = run_cli("skeleton", "coco18")
    assert r.returncode == 0 and "r_shoulder" in r.stdout and "18 joints" in r.stdout
    assert "unknown skeleton 'smpl'" in one_error_line(run_cli("skeleton", "smpl"))


def test_features_command_summary(song):
    r = run_cli("features", str(song), "--duration", "8")
    assert r.returncode == 0, r.stderr
    assert "200 frames x 28 features" in r.stdout and "beat_phase_sin" in r.stdout


def test_dataset_with_no_usable_sequence(dwm_dir, tmp_path):
    bad = tmp_path / "DANCE_W_1"
    bad.mkdir()
    shutil.copy(dwm_dir / "DANCE_W_1" / "config.json", bad / "config.json")
    r = run_cli("dataset", str(tmp_path), "--quiet")
    line = one_error_line(r)
    assert "no usable sequence" in line
    assert "skipping" in r.stderr and "DANCE_W_1" in r.stderr


def test_devices_without_portaudio_devices():
    r = run_cli("devices")
    # This machine has PortAudio but no sound card: a listing or a clear sentence, never a crash.
    assert r.returncode in (0, 2) and "Traceback" not in r.stderr
    assert "devices" in r.stdout or "livedance: error:" in r.stderr


def test_devices_lists_the_virtual_pulse_devices():
    from pulse import VirtualMic, missing_tools

    if missing_tools():
        import pytest

        pytest.skip("PulseAudio tools missing")
    import subprocess
    import sys

    from helpers import REPO

    with VirtualMic() as server:
        for extra, words in (([], "default input"), (["--output"], "default output")):
            r = subprocess.run([sys.executable, "-m", "livedance", "devices", *extra],
                               cwd=REPO, env=server.env, capture_output=True, text=True,
                               timeout=60)  # fmt: skip
            assert r.returncode == 0, r.stderr
            assert "pulse" in r.stdout and words in r.stdout
            row = next(ln for ln in r.stdout.splitlines() if " pulse " in ln)
            assert row.split()[-1].isdigit() and int(row.split()[-2]) >= 1  # rate, channels


BAD_NUMBERS = [
    (["replay", "x.mp3", "--start", "nan"], "--start 'nan' must be a finite number"),
    (["replay", "x.mp3", "--duration", "nan"], "--duration 'nan' must be a finite number"),
    (["replay", "x.mp3", "--duration", "-1"], "--duration -1 must be positive"),
    (["replay", "x.mp3", "--seed", "1e20"], "--seed 1e20 must be at least 0 and at most"),
    (["replay", "x.mp3", "--seed", "1.5"], "--seed '1.5' must be a whole number"),
    (["replay", "x.mp3", "--size", "0x0"], "--size '0x0' is not WIDTHxHEIGHT"),
    (["live", "--duration", "nan"], "--duration 'nan' must be a finite number"),
    (["live", "--duration", "inf"], "--duration 'inf' must be a finite number"),
    (["play", "x.mp3", "--start", "-3"], "--start -3 must be at least 0"),
    (["features", "x.mp3", "--frames", "0"], "--frames 0 must be at least 1"),
    (["demo", "--seconds", "0"], "--seconds 0 must be at least 1"),
    (["demo", "--seconds", "nan"], "--seconds 'nan' must be a finite number"),
    (["demo", "--seconds", "1e12"], "--seconds 1e12 must be at least 1 and at most 3600"),
    (["demo", "--bpm", "0"], "--bpm 0 must be at least 30"),
    (["eval", "--clip", "-1"], "--clip -1 must be at least 0"),
    (["eval", "--seeds", "0"], "--seeds 0 must be at least 1"),
    (["eval", "--seeds", "2.5"], "--seeds '2.5' must be a whole number"),
    (["train", "--data", "d", "--epochs", "0"], "--epochs 0 must be at least 1"),
    (["train", "--data", "d", "--max-minutes", "nan"], "--max-minutes 'nan' must be a finite"),
    (["render", "p.npz", "--fps", "0"], "--fps 0 must be positive"),
    (["replay", "x.mp3", "--jobs", "0"], "--jobs 0 must be at least 1"),
]


@pytest.mark.parametrize(("argv", "words"), BAD_NUMBERS)
def test_degenerate_numbers_are_refused_before_any_work(argv, words, capsys):
    from livedance.cli.main import main

    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.startswith("livedance: error: ") and err.count("\n") == 1, err
    assert words in err


@pytest.mark.parametrize(
    ("argv", "words"),
    [
        (["live", "--headles"], "--headles (did you mean --headless?)"),
        (["replay", "x.mp3", "--vid", "v.mp4"], "unrecognized arguments: --vid"),
        (["play", "x.mp3", "--dur", "3"], "unrecognized arguments: --dur"),
        (["render", "{tmp}/p.npz", "--out", "{tmp}/x.avi"], "unknown video extension '.avi'"),
        (["train", "--data", "{tmp}", "--out", "{tmp}/t.txt"], "unknown checkpoint extension"),
        (["train", "--data", "{tmp}", "--config", "{tmp}/nan.toml"], "lr must be a finite number"),
        (["nosuchcommand"], "invalid choice: 'nosuchcommand'"),
    ],
)
def test_mistyped_and_refused_on_the_command_line(argv, words, tmp_path, capsys):
    """No abbreviations (argparse would take --vid for --video); bad outputs refused up front."""
    from livedance.cli.main import main

    (tmp_path / "nan.toml").write_text("[train]\nlr = nan\n")
    assert main([a.format(tmp=tmp_path) for a in argv]) == 2
    err = capsys.readouterr().err
    assert err.startswith("livedance: error: ") and err.count("\n") == 1, err
    assert words in err


def test_render_warns_about_all_nan_poses_and_short_audio(tmp_path):
    import numpy as np
    from helpers import music, write_wav

    from livedance.sinks.posefile import PoseFile, save_poses
    from livedance.skeleton import DWM23

    poses = np.full((50, DWM23.n_joints, 3), np.nan, np.float32)  # 2 s
    save_poses(tmp_path / "p.npz", PoseFile(poses, None, 25.0, "dwm23", list(DWM23.joint_names)))
    wav = write_wav(tmp_path / "a.wav", music(1.0, 22050), 22050)  # 1 s
    r = run_cli("render", str(tmp_path / "p.npz"), "--audio", str(wav), "--quiet",
                "--out", str(tmp_path / "v.mp4"))  # fmt: skip
    assert r.returncode == 0, r.stderr
    warnings = [ln for ln in r.stderr.splitlines() if ln.startswith("livedance: warning:")]
    assert len(warnings) == 2
    assert "every pose in the file is NaN" in warnings[0]
    assert "shorter than the 2.00 s of poses" in warnings[1]
