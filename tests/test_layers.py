"""The import rules of docs/architecture.md hold (import-linter, contracts in pyproject.toml),
and the command layer builds its parsers without the heavy libraries."""

from __future__ import annotations

import shutil
import subprocess
import sys

import pytest
from helpers import REPO


def test_import_contracts_are_kept():
    exe = shutil.which("lint-imports") or str(REPO / ".venv" / "bin" / "lint-imports")
    if not shutil.which(exe):
        pytest.fail("lint-imports (import-linter) is not installed: pip install -e '.[dev]'")
    r = subprocess.run([exe, "--no-cache"], cwd=REPO, capture_output=True, text=True, timeout=120)
    broken = [ln for ln in r.stdout.splitlines() if ln.rstrip().endswith("BROKEN")]
    assert r.returncode == 0 and not broken, (
        "broken import contracts: " + "; ".join(broken) + ("\n" + r.stdout[-3000:])
    )


HEAVY = ("torch", "numba", "moderngl", "glfw", "av", "aubio", "sounddevice", "matplotlib")


@pytest.mark.parametrize(
    "argv",
    [["--help"], ["skeleton", "dwm23"], ["live", "--help"], ["replay", "--help"],
     ["train", "--help"], ["eval", "--help"], ["render", "--help"]],
)  # fmt: skip
def test_help_and_small_commands_import_nothing_heavy(argv):
    code = (
        "import sys\n"
        "from livedance.cli.main import main\n"
        "try:\n"
        f"    main({argv!r})\n"
        "except SystemExit:\n"
        "    pass\n"
        f"print(sorted(m for m in {HEAVY!r} if m in sys.modules))\n"
    )
    r = subprocess.run([sys.executable, "-c", code], cwd=REPO, capture_output=True, text=True,
                       timeout=60)  # fmt: skip
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip().splitlines()[-1] == "[]", r.stdout


def test_every_registered_command_builds_and_agrees_with_its_module():
    from livedance.cli.main import COMMANDS, build_parser

    parser = build_parser("*")
    sub = next(a for a in parser._actions if a.dest == "command")
    assert set(sub.choices) == set(COMMANDS)
    for name, p in sub.choices.items():
        assert p.get_default("func") is not None, name


def test_the_cli_constants_match_the_packages():
    from livedance.cli.options import DEFAULT_OSC_PORT
    from livedance.cli.train import ARCHS as CLI_ARCHS
    from livedance.model.network import ARCHS
    from livedance.sinks.osc import DEFAULT_PORT

    assert CLI_ARCHS == ARCHS and DEFAULT_OSC_PORT == DEFAULT_PORT


def test_a_dancer_loads_and_steps_without_torch(tmp_path):
    """``live`` starts without importing torch: the checkpoint reader, the Dancer and the
    compiled step are torch-free (the PyTorch model is built only when asked for)."""
    from helpers import tiny_checkpoint

    tiny = tiny_checkpoint(tmp_path / "tiny.pt")
    code = (
        "import sys\n"
        "import numpy as np\n"
        "from livedance.model.dancer import load_dancer\n"
        "from livedance.model import DETERMINISTIC_MODEL, SAMPLING_MODEL\n"
        f"for path in [{str(tiny)!r}, DETERMINISTIC_MODEL, SAMPLING_MODEL]:\n"
        "    d = load_dancer(path)\n"
        "    joints, root = d.step(np.zeros(28, np.float32))\n"
        "    assert np.isfinite(joints).all() and d.fast is not None\n"
        "print('torch' in sys.modules)\n"
        "d.model\n"  # the PyTorch model, on demand
        "print('torch' in sys.modules)\n"
    )
    r = subprocess.run([sys.executable, "-c", code], cwd=REPO, capture_output=True, text=True,
                       timeout=120)  # fmt: skip
    assert r.returncode == 0, r.stderr
    assert r.stdout.split() == ["False", "True"], r.stdout
