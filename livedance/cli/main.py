"""The ``livedance`` command line: a static registry of commands, each imported only when run.

``livedance --help`` lists the commands from ``COMMANDS`` without importing any of them, and
``livedance CMD ...`` imports just ``livedance.cli.CMD``, whose ``add_parser(sub)`` builds its
options and sets ``func``. Command modules import nothing heavy at module level (torch, numba,
moderngl load inside the function that runs the command), so help and the small commands are
instant.
"""

from __future__ import annotations

import argparse
import difflib
import importlib
import logging
import re
import signal
import sys
import threading

from livedance import __version__
from livedance.errors import LivedanceError

# name -> one line of help; the module is livedance.cli.<name>.
COMMANDS: dict[str, str] = {
    "demo": "the built-in demo: synthesised music -> demo.mp4 and demo.npz",
    "live": "dance to a microphone live: poses to OSC and a window",
    "play": "play a song while the dancer moves and OSC streams, in sync with the sound",
    "replay": "dance to songs offline: pose files and/or MP4 videos",
    "render": "render a pose file to an MP4 video with sound",
    "train": "train a dance model on a dataset",
    "eval": "evaluate a model against ground truth and controls",
    "devices": "list audio input (or --output) devices",
    "features": "print the music features of an audio file",
    "dataset": "load a dataset and summarise it",
    "skeleton": "show a skeleton's joints and bones",
    "convert": "convert a pose file to BVH or glTF (.glb, .vrma) for animation tools",
}


class Parser(argparse.ArgumentParser):
    """argparse with the project's error form: one ``livedance: error:`` line, exit code 2.

    Abbreviated options are refused (``--headles`` is not ``--headless``); an unknown option
    is named with the closest real one.
    """

    def __init__(self, *args, **kwargs) -> None:
        kwargs.setdefault("allow_abbrev", False)
        super().__init__(*args, **kwargs)

    def error(self, message: str) -> None:  # type: ignore[override]
        # "argument --size: --size 'big' is not ..." -> "--size 'big' is not ..."
        message = re.sub(r"^argument (\S+): (?=\1\b)", "", message)
        if message.startswith("unrecognized arguments:"):
            parsers = [self] + [
                p for a in self._actions if isinstance(a, argparse._SubParsersAction)
                for name, p in a.choices.items() if name == getattr(self, "command", None)
            ]  # fmt: skip
            known = [s for p in parsers for a in p._actions for s in a.option_strings]
            for word in message.split(":", 1)[1].split():
                close = difflib.get_close_matches(word.split("=")[0], known, n=1)
                if word.startswith("-") and close:
                    message += f" (did you mean {close[0]}?)"
                    break
        hint = self.prog  # a script of the project's own (models/*.py) is named as it is
        if self.prog.startswith("livedance"):
            cmd = getattr(self, "command", None) or self.prog.removeprefix("livedance").strip()
            hint = f"livedance {cmd}" if cmd else "livedance"
        print(f"livedance: error: {message} (see '{hint} --help')", file=sys.stderr)
        sys.exit(2)


def build_parser(command: str | None = None) -> Parser:
    """The parser; with ``command``, that command's options too (all of them: ``"*"``)."""
    parser = Parser(
        prog="livedance",
        description="A skeleton that dances to music, live: microphone or file in, "
        "poses out (window, video, pose files, OSC).",
    )
    parser.add_argument("--version", action="version", version=f"livedance {__version__}")
    parser.command = command if command in COMMANDS else None
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=Parser)
    for name, help_text in COMMANDS.items():
        if command in (name, "*"):
            importlib.import_module(f"livedance.cli.{name}").add_parser(sub)
        else:
            sub.add_parser(name, help=help_text, add_help=False)
    return parser


def _command_in(argv: list[str]) -> str | None:
    """The command named in ``argv`` (the first word that is not an option), if known."""
    word = next((a for a in argv if not a.startswith("-")), None)
    return word if word in COMMANDS else None


class _LowerLevelFormatter(logging.Formatter):
    """``livedance: warning: ...``, as the one-line errors read."""

    def format(self, record: logging.LogRecord) -> str:
        record.levelname = record.levelname.lower()
        return super().format(record)


def _setup_logging() -> None:
    """Warnings (a skipped sequence, a truncated file) as one 'livedance: warning:' line each."""
    log = logging.getLogger("livedance")
    if not log.handlers:
        handler = logging.StreamHandler(sys.stderr)
        handler.setFormatter(_LowerLevelFormatter("livedance: %(levelname)s: %(message)s"))
        log.addHandler(handler)
        log.setLevel(logging.INFO)
        log.propagate = False


class Terminated(BaseException):
    """SIGTERM or SIGHUP: unwinds like Ctrl-C, so every ``finally`` runs and no part file stays."""

    def __init__(self, signum: int) -> None:
        super().__init__(signum)
        self.signum = signum


def _terminate(signum: int, frame) -> None:
    raise Terminated(signum)


def _stop_signals() -> None:
    """SIGTERM and SIGHUP stop a command as Ctrl-C does (``live`` and ``play`` set their own)."""
    if threading.current_thread() is threading.main_thread():
        for sig in (signal.SIGTERM, getattr(signal, "SIGHUP", None)):
            if sig is not None:
                signal.signal(sig, _terminate)


def run_study(work) -> int:
    """Run a study script's ``work()`` (``models/*.py``): 0, or 2 after one ``livedance: error:``
    line naming the bad file or value (a ``LivedanceError`` or an ``OSError``)."""
    try:
        work()
    except (LivedanceError, OSError) as err:
        print(f"livedance: error: {err}", file=sys.stderr)
        return 2
    return 0


def main(argv: list[str] | None = None) -> int:
    _setup_logging()
    _stop_signals()
    argv = list(sys.argv[1:] if argv is None else argv)
    parser = build_parser(_command_in(argv))
    try:
        args = parser.parse_args(argv)
    except SystemExit as done:  # --help, --version, or Parser.error's one line
        return int(done.code or 0)
    if not getattr(args, "func", None):
        parser.print_help()
        return 0
    try:
        return int(args.func(args) or 0)
    except LivedanceError as err:
        print(f"livedance: error: {err}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("livedance: interrupted", file=sys.stderr)
        return 130
    except Terminated as t:
        print(f"livedance: stopped by {signal.Signals(t.signum).name}", file=sys.stderr)
        return 128 + t.signum


if __name__ == "__main__":
    sys.exit(main())
