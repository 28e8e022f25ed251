"""Shared pytest fixtures. Sections are owned by the modules they serve."""

from __future__ import annotations

import os
import sys
from pathlib import Path

import pytest

# --- data and audio (lead) -------------------------------------------------------------------
from helpers import DATA_DIR, REPO, music, write_wav  # noqa: F401  (re-exported for fixtures)


@pytest.fixture(scope="session")
def dwm_dir() -> Path:
    """The shared Dance-with-Melody dataset (tests that need it skip when it is absent)."""
    if not DATA_DIR.is_dir():
        pytest.skip(f"shared dataset not found at {DATA_DIR}")
    return DATA_DIR


@pytest.fixture(scope="session")
def song(dwm_dir: Path) -> Path:
    """One real MP3 of the shared data."""
    return dwm_dir / "DANCE_C_2" / "audio.mp3"


# --- OpenGL (renderer) -----------------------------------------------------------------------
@pytest.fixture(scope="session")
def gl_ctx():
    """One standalone EGL moderngl context for the whole session (Mesa llvmpipe here)."""
    from livedance.errors import DeviceError
    from livedance.render.headless import create_headless_context

    try:
        ctx = create_headless_context()
    except DeviceError as err:
        pytest.skip(str(err))
    yield ctx
    ctx.release()


# --- scheduling (make test runs two pytest-xdist workers, --dist loadgroup) ---------------
# Files that start an X server share a group: two Xvfb started at once by two workers were seen
# to take each other's display away. Every other file is a group of its own, so a module's
# fixtures (a live run serving a dozen checks) are built once, on one worker.
DISPLAY_FILES = {"test_live.py", "test_render.py"}


def pytest_collection_modifyitems(config, items):
    """Files with slow tests first, so that the long ones (live runs, CLI replays, eval) start
    early and the short files fill in after them, rather than a long file starting last. The
    sort is stable: every file stays together, in its own order."""
    slow_files = {item.path for item in items if item.get_closest_marker("slow")}
    items.sort(key=lambda item: item.path not in slow_files)
    for item in items:
        name = item.path.name
        item.add_marker(pytest.mark.xdist_group("display" if name in DISPLAY_FILES else name))


# --- torch (every test that uses it) ----------------------------------------------------------
# Files whose tests measure real time (live and played streams, their pacing and recovery). Under
# pytest-xdist every other test runs at a lower CPU priority (nice 5), so that the worker
# busy with training or evaluation does not starve the live processes of the other one (a
# play test's frame gaps and a fault run's clock were seen off by that). Only where the nice
# value can be put back (root), and only with workers: a single process keeps its priority.
REALTIME_FILES = {"test_live.py", "test_faults.py", "test_play.py", "test_gate.py",
                  "test_vmc.py", "test_osc.py", "test_capture.py", "test_control.py",
                  "test_cli.py"}  # fmt: skip
BACKGROUND_NICE = 5
_renice = (
    bool(os.environ.get("PYTEST_XDIST_WORKER")) and hasattr(os, "geteuid") and os.geteuid() == 0
)


@pytest.hookimpl(tryfirst=True)
def pytest_runtest_setup(item):
    """PyTorch on one thread, as the ``Dancer`` and training run it: on two cores shared with
    the other worker, torch's default of one thread per core made the small models of the tests
    10-40x slower (its threads wait on each other). Torch is imported by the test modules
    themselves, if at all; this imports nothing. Then the priority (``REALTIME_FILES``)."""
    torch = sys.modules.get("torch")
    if torch is not None and torch.get_num_threads() != 1:
        torch.set_num_threads(1)
    if _renice:
        want = 0 if item.path.name in REALTIME_FILES else BACKGROUND_NICE
        try:
            if os.getpriority(os.PRIO_PROCESS, 0) != want:
                os.setpriority(os.PRIO_PROCESS, 0, want)
        except OSError:
            pass


# --- every test's random draws (lead) --------------------------------------------------------
@pytest.fixture(autouse=True)
def _seeded_torch():
    """torch's global generator seeded before every test, so that a test's unseeded draws
    (``torch.randn``) are the same whatever ran before it in its pytest-xdist worker: a test that
    passed for some draws and not others failed at random (one pose in ten failed the bone-loss
    test, stop 41). Only where torch is imported already: a test may check that it is not."""
    torch = sys.modules.get("torch")
    if torch is not None:
        torch.manual_seed(0)
    yield
