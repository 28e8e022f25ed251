"""Options that several commands share, and the one validation every numeric option goes through.

Each ``add_*`` function adds a group of options to a command's parser with the same names,
defaults and help everywhere; the ``*_type`` factories are argparse ``type=`` callables that
refuse NaN, infinities and out-of-range values with a sentence naming the option and the value
(argparse turns the ``ArgumentTypeError`` into the one ``livedance: error:`` line).

Nothing heavy is imported here: building a parser must stay instant.
"""

from __future__ import annotations

import argparse
import math
import re

DEFAULT_OSC_PORT = 9000  # livedance.sinks.osc.DEFAULT_PORT; tests/test_cli.py checks they agree
DEFAULT_VMC_PORT = 39539  # livedance.sinks.vmc.DEFAULT_PORT; tests/test_vmc.py checks they agree
DEFAULT_VIDEO_SIZE = (1280, 720)  # livedance.render.video.DEFAULT_SIZE
DEFAULT_WINDOW_SIZE = (1280, 720)
DEFAULT_GATE_DB = -50.0  # livedance.run.gate.DEFAULT_GATE_DB; tests/test_gate.py checks they agree
CAMERAS = ("follow", "front", "side", "orbit")  # livedance.render.scene.CAMERAS
WINDOW_KEYS = (
    "window keys: space pauses the picture, left/right arrows turn the camera around the "
    "dancer, up/down tilt it, + and - zoom, f toggles fullscreen, q or Esc quits"
)
MAX_SEED = 2**32 - 1


def number_type(
    option: str,
    *,
    lo: float | None = None,
    hi: float | None = None,
    lo_open: bool = False,
    integer: bool = False,
):
    """An argparse ``type`` for ``option``: a finite number within [lo, hi] (lo excluded if open).

    Args:
        option: the flag's name, used in the error message (``--duration``).
        lo, hi: the bounds (None: unbounded on that side).
        lo_open: the lower bound itself is refused (``> 0`` instead of ``>= 0``).
        integer: the value must be a whole number (``3`` or ``3.0``, not ``3.5``).
    """

    def parse(text: str) -> float | int:
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{option} {text!r} is not a number") from None
        if not math.isfinite(value):
            raise argparse.ArgumentTypeError(f"{option} {text!r} must be a finite number")
        if integer and value != int(value):
            raise argparse.ArgumentTypeError(f"{option} {text!r} must be a whole number")
        low_bad = lo is not None and (value <= lo if lo_open else value < lo)
        if low_bad or (hi is not None and value > hi):
            parts = []
            if lo is not None:
                parts.append("positive" if lo_open and lo == 0 else
                             f"above {lo:g}" if lo_open else f"at least {lo:g}")  # fmt: skip
            if hi is not None:
                parts.append(f"at most {hi:g}")
            raise argparse.ArgumentTypeError(f"{option} {text} must be {' and '.join(parts)}")
        return int(value) if integer else value

    return parse


def seconds_type(option: str, *, zero: bool = False, hi: float = 7 * 24 * 3600.0):
    """Seconds: positive (or >= 0 with ``zero``), finite, at most a week by default."""
    return number_type(option, lo=0.0, hi=hi, lo_open=not zero)


def seed_type(option: str = "--seed"):
    return number_type(option, lo=0, hi=MAX_SEED, integer=True)


def parse_size(text: str, option: str = "--size") -> tuple[int, int]:
    """``"1280x720"`` -> (1280, 720); ``ValueError`` naming the text otherwise."""
    m = re.fullmatch(r"\s*(\d+)\s*[xX]\s*(\d+)\s*", text)
    if not m or min(int(m[1]), int(m[2])) < 2 or max(int(m[1]), int(m[2])) > 8192:
        raise ValueError(f"{option} {text!r} is not WIDTHxHEIGHT between 2x2 and 8192x8192")
    return int(m[1]), int(m[2])


def size_type(option: str = "--size"):
    def parse(text: str) -> tuple[int, int]:
        try:
            return parse_size(text, option)
        except ValueError as err:
            raise argparse.ArgumentTypeError(str(err)) from None

    return parse


# -- option groups ----------------------------------------------------------------------------


def add_model(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--model",
        metavar="PATH",
        help="checkpoint (default: models/lstm-sa-sampling-dwm23.pt, the sampling LSTM-SA; "
        "the paper's deterministic one: models/lstm-sa-dwm23.pt)",
    )


def add_osc(p: argparse.ArgumentParser) -> None:
    p.add_argument("--osc", action="append", metavar="HOST:PORT",
                   help=f"send OSC here (repeatable; default 127.0.0.1:{DEFAULT_OSC_PORT})")  # fmt: skip
    p.add_argument("--broadcast", action="store_true",
                   help="allow broadcast OSC targets, e.g. --osc 192.168.1.255:9000")  # fmt: skip


def add_span(p: argparse.ArgumentParser, what: str = "use") -> None:
    p.add_argument("--start", type=seconds_type("--start", zero=True), default=0.0,
                   metavar="SEC", help="start at SEC seconds into the song (0)")  # fmt: skip
    p.add_argument("--duration", type=seconds_type("--duration"), default=None,
                   metavar="SEC", help=f"{what} SEC seconds (default: to the end)")  # fmt: skip


def add_size(p: argparse.ArgumentParser, default: tuple[int, int] | None = DEFAULT_VIDEO_SIZE):
    shown = f"{default[0]}x{default[1]}" if default else "the default"
    p.add_argument("--size", type=size_type(), default=default, metavar="WxH",
                   help=f"video size ({shown}); odd numbers are rounded down to even ones "
                   "(H.264 needs them), with a warning")  # fmt: skip


def even_video_size(size: tuple[int, int], option: str = "--size") -> tuple[int, int]:
    """``size`` rounded down to even numbers; says so (one warning line) when it changes."""
    import logging

    w, h = int(size[0]), int(size[1])
    even = (w - w % 2, h - h % 2)
    if even != (w, h):
        logging.getLogger("livedance").warning(
            "%s %dx%d rounded down to %dx%d: video sizes must be even", option, w, h, *even
        )
    return even


def color_type(option: str = "--background"):
    def parse(text: str):
        from livedance.render.scene import parse_color  # numpy only: cheap

        try:
            return parse_color(text)
        except ValueError as err:
            raise argparse.ArgumentTypeError(f"{option} {err}") from None

    return parse


def add_view(p: argparse.ArgumentParser, *, config: bool = False) -> None:
    """What the picture shows: ``--camera``, ``--no-trail``, ``--no-floor``, ``--background``.

    With ``config`` the defaults are None (a ``--config`` file may set them; ``resolve``).
    """
    p.add_argument("--camera", choices=CAMERAS, default=None if config else "follow",
                   help="camera: follow (trails the dancer from one side, the default), front "
                   "(turns with the dancer to face them), side (the same from their left), orbit "
                   "(circles them, 12 degrees a second)")  # fmt: skip
    p.add_argument("--no-trail", dest="trail", action="store_false",
                   default=None if config else True,
                   help="do not draw the dancer's path on the floor")  # fmt: skip
    p.add_argument("--no-floor", dest="floor", action="store_false",
                   default=None if config else True, help="do not draw the floor grid")  # fmt: skip
    p.add_argument("--background", type=color_type(), metavar="COLOR", default=None,
                   help="background: transparent (a video then keeps alpha: write .mov, ProRes "
                   "4444), a name (black, white, green, blue, magenta, grey), #rrggbb or r,g,b "
                   "(default: dark blue-grey)")  # fmt: skip


def add_window(p: argparse.ArgumentParser) -> None:
    """The window of ``live`` and ``play``: size, fullscreen, monitor (``--config`` may set them)."""
    p.add_argument("--size", type=size_type(), default=None, metavar="WxH",
                   help=f"window size ({DEFAULT_WINDOW_SIZE[0]}x{DEFAULT_WINDOW_SIZE[1]})")  # fmt: skip
    p.add_argument("--fullscreen", action="store_true", default=None,
                   help="open the window fullscreen (f toggles it)")  # fmt: skip
    p.add_argument("--monitor", type=number_type("--monitor", lo=0, hi=64, integer=True),
                   metavar="N", default=None,
                   help="monitor for fullscreen: 0 is the first (default: the primary)")  # fmt: skip


def gate_type(text: str) -> float | str:
    """``--gate``: a level in dBFS (-120 .. 0), or ``"off"``."""
    if str(text).strip().lower() == "off":
        return "off"
    try:
        float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"--gate {text!r} must be a level in dBFS (e.g. -50) or off"
        ) from None
    return number_type("--gate", lo=-120.0, hi=0.0)(text)


def add_gate(p: argparse.ArgumentParser) -> None:
    """Rest in silence (``--gate DB`` / ``off``) and the input gain (``--config`` may set them)."""
    p.add_argument("--gate", type=gate_type, metavar="DB|off", default=None,
                   help="rest in silence: below DB dBFS of input level for half a second the "
                   "dancer eases into an idle sway, and dances again when the music returns; "
                   f"off: always dance (default {DEFAULT_GATE_DB:g}; see docs/osc.md)")  # fmt: skip
    p.add_argument("--gain", type=number_type("--gain", lo=-60.0, hi=60.0), metavar="DB",
                   default=None,
                   help="amplify the input by DB decibels before the analysis (quiet inputs; "
                   "the status line shows the level; default 0)")  # fmt: skip


def add_smooth(p: argparse.ArgumentParser) -> None:
    p.add_argument("--smooth", action="store_true", default=None,
                   help="One-Euro smoothing of the joint positions sent and drawn (1.5 Hz at "
                   "rest, +1 Hz per m/s; see docs/osc.md)")  # fmt: skip
    p.add_argument("--osc-rate", type=number_type("--osc-rate", lo=0.0, hi=240.0, lo_open=True),
                   metavar="HZ", default=None,
                   help="OSC: send frames interpolated between the model's poses at HZ (e.g. "
                   "60, for receivers that want their own frame rate; 40 ms behind; default: "
                   "one per pose, 25 Hz)")  # fmt: skip


def add_input(p: argparse.ArgumentParser) -> None:
    p.add_argument("--input", "--device", dest="input", metavar="DEVICE", default=None,
                   help="input device: index or part of its name "
                   "(see 'livedance devices'; default: the default input)")  # fmt: skip


def add_seed(p: argparse.ArgumentParser, what: str = "the dance") -> None:
    p.add_argument("--seed", type=seed_type(), default=0, metavar="N",
                   help=f"seed of {what} (0): another seed, another dance to the same music; the "
                   "same seed, song and model give the same poses. A deterministic model "
                   "(lstm-sa-dwm23.pt) has no draws: the seed changes nothing there")  # fmt: skip


def add_temperature(p: argparse.ArgumentParser) -> None:
    p.add_argument("--temperature", type=number_type("--temperature", lo=0.0, hi=10.0),
                   default=1.0, metavar="T",
                   help="sampling temperature of a sampling model (1: the learnt spread; lower "
                   "is calmer, 0 deterministic; no effect on deterministic models)")  # fmt: skip


def add_tempo_follow(p: argparse.ArgumentParser) -> None:
    """``--no-tempo-follow`` and ``--tempo-rate R``: how fast the dance steps."""
    from livedance.model.clock import MAX_FIXED, MIN_FIXED

    p.add_argument("--no-tempo-follow", dest="tempo_follow", action="store_false",
                   help="the tempo clock off: dance at the training songs' tempo even where a "
                   "waltz is played faster or slower (the default model follows such a waltz "
                   "once it has heard it for 30 s)")  # fmt: skip
    p.add_argument("--tempo-rate", type=number_type("--tempo-rate", lo=MIN_FIXED, hi=MAX_FIXED),
                   default=None, metavar="R",
                   help=f"the music is R times as fast as the training songs' ({MIN_FIXED:g}-"
                   f"{MAX_FIXED:g}; e.g. 0.8 for a waltz a DJ plays at 0.8): the dance steps R "
                   "times as often as at the training tempo, from the first frame and "
                   "whatever the tempo clock reads; for music the clock does not follow "
                   "(another genre, a fast waltz it hears as a rumba) or follows wrongly. Any "
                   "model (default: the clock's reading)")  # fmt: skip


def genre_type(text: str) -> str | None:
    """``--genre``'s argparse ``type``: a genre's name or code -> its code, ``auto`` -> None."""
    from livedance.data.dwm import genre_code

    try:
        return genre_code(text)
    except ValueError as err:
        raise argparse.ArgumentTypeError(f"--genre {err}") from None


def add_genre(p: argparse.ArgumentParser) -> None:
    """``--genre NAME``: the music's genre set by hand (``Dancer.fixed_genre``)."""
    p.add_argument("--genre", type=genre_type, default=None, metavar="NAME",
                   help="the music's genre set by hand: cha-cha, rumba, tango or waltz, danced "
                   "as that genre from the first frame whatever the model's music genre "
                   "estimator hears (it hears some songs' openings as another genre); a model "
                   "with a music genre reading, the default one (default: auto, the "
                   "estimator's reading)")  # fmt: skip


def add_sampling(p: argparse.ArgumentParser) -> None:
    """``--temperature T``, ``--seed N``, ``--no-tempo-follow``, ``--tempo-rate R`` and
    ``--genre NAME``."""
    add_temperature(p)
    add_seed(p, "the dance's random draws")
    add_tempo_follow(p)
    add_genre(p)


def add_quiet(p: argparse.ArgumentParser, what: str = "no progress bar") -> None:
    p.add_argument("--quiet", dest="quiet", action="store_true", help=what)
    # the old name, still accepted, no longer listed
    p.add_argument("--no-progress", dest="quiet", action="store_true", help=argparse.SUPPRESS)


def add_headless(p: argparse.ArgumentParser, *, config: bool = False) -> None:
    p.add_argument("--headless", action="store_true", default=None if config else False,
                   help="no window: OSC and status only")  # fmt: skip


def add_vmc(p: argparse.ArgumentParser, *, smoothing: bool) -> None:
    """``--vmc`` targets and their options; One-Euro smoothing on by default where
    ``smoothing`` (live input), off for files."""
    p.add_argument("--vmc", action="append", metavar="HOST[:PORT]",
                   help="also drive an avatar: bone rotations over the VMC protocol to VSeeFace, "
                   f"Warudo, VNyan, EVMC4U ... (repeatable; port {DEFAULT_VMC_PORT} if left "
                   "out; see docs/avatar.md)")  # fmt: skip
    p.add_argument("--vmc-no-bundle", action="store_true",
                   help="VMC: one datagram per message, for receivers that take no bundles")  # fmt: skip
    p.add_argument("--vmc-rate", type=number_type("--vmc-rate", lo=0.0, hi=240.0, lo_open=True),
                   metavar="HZ", help="VMC: send frames interpolated between the model's poses "
                   "at HZ (e.g. 60; default: one per pose, 25 Hz)")  # fmt: skip
    p.add_argument("--vmc-smoothing", action=argparse.BooleanOptionalAction, default=smoothing,
                   help="VMC: One-Euro smoothing of the bone rotations (default: "
                   f"{'on' if smoothing else 'off'})")  # fmt: skip


def vmc_targets(args: argparse.Namespace) -> list:
    """The ``--vmc`` targets parsed; a target without a port gets the VMC receiver's."""
    from livedance.errors import DeviceError
    from livedance.sinks.osc import parse_target

    out = []
    for text in args.vmc or []:
        t = text.strip()
        bare = (t.startswith("[") and t.endswith("]")) or (":" not in t)
        try:
            out.append(parse_target(f"{t}:{DEFAULT_VMC_PORT}" if bare else t))
        except DeviceError as err:  # the same rules as --osc, said for --vmc
            msg = str(err).replace("OSC target", "VMC target").replace(":9000", ":39539")
            raise DeviceError(msg) from None
    return out


def osc_targets(args: argparse.Namespace) -> list:
    """The ``--osc`` targets parsed (the default target when none is given)."""
    from livedance.sinks.osc import parse_target

    return [parse_target(t) for t in (args.osc or [f"127.0.0.1:{DEFAULT_OSC_PORT}"])]


# -- live and play: the show's settings, from flags, a --config file and the defaults ---------

SHOW_DEFAULTS = {
    "input": None,
    "osc": None,
    "vmc": None,
    "headless": False,
    "size": DEFAULT_WINDOW_SIZE,
    "fullscreen": False,
    "monitor": None,
    "camera": "follow",
    "background": None,
    "trail": True,
    "floor": True,
    "gate": DEFAULT_GATE_DB,
    "gain": 0.0,
    "smooth": False,
    "osc_rate": None,
    "model": None,
    "control_port": None,
}


def apply_config(args: argparse.Namespace, config_path: str | None) -> None:
    """Fill what the command line left unset from the ``--config`` file, then the defaults.

    A flag given on the command line always wins; keys the parser lacks (``input`` on
    ``play``) are ignored. Raises ``ConfigError`` for a bad file (``run.liveconfig``).
    """
    given: dict = {}
    if config_path:
        from livedance.run.liveconfig import load_live_config

        given = load_live_config(config_path).given()
        if "size" in given:
            given["size"] = parse_size(given["size"], "size")
        if "background" in given:
            from livedance.errors import ConfigError
            from livedance.render.scene import parse_color

            try:
                given["background"] = parse_color(given["background"])
            except ValueError as err:
                raise ConfigError(f"{config_path}: background {err}") from None
        if "gate" in given and isinstance(given["gate"], str):
            given["gate"] = "off"
        if "input" in given:
            given["input"] = str(given["input"])
    for key, default in SHOW_DEFAULTS.items():
        if not hasattr(args, key) or getattr(args, key) is not None:
            continue
        setattr(args, key, given.get(key, default))


def show_options(args: argparse.Namespace) -> dict:
    """The ``SessionOptions`` fields of the picture, the gate and smoothing, from ``args``."""
    gate = getattr(args, "gate", DEFAULT_GATE_DB)
    return {
        "gate_db": None if gate == "off" else gate,
        "gain_db": getattr(args, "gain", 0.0) or 0.0,
        "smooth": bool(getattr(args, "smooth", False)),
        "osc_rate": getattr(args, "osc_rate", None),
        "window_size": tuple(getattr(args, "size", DEFAULT_WINDOW_SIZE)),
        "camera": getattr(args, "camera", "follow"),
        "trail": getattr(args, "trail", True),
        "floor": getattr(args, "floor", True),
        "background": getattr(args, "background", None),
        "fullscreen": bool(getattr(args, "fullscreen", False)),
        "tempo_follow": bool(getattr(args, "tempo_follow", True)),
        "tempo_rate": getattr(args, "tempo_rate", None),
        "genre": getattr(args, "genre", None),
        "monitor": getattr(args, "monitor", None),
    }


def add_show(p: argparse.ArgumentParser) -> None:
    """Everything ``live`` and ``play`` share beyond OSC and VMC: window, picture, gate, smoothing."""
    g = p.add_argument_group("window and picture")
    add_window(g)
    add_view(g, config=True)
    g = p.add_argument_group("rest in silence")
    add_gate(g)
    g = p.add_argument_group("smoothing")
    add_smooth(g)
