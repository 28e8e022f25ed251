"""``livedance replay``: dance to songs offline, pose files and/or MP4 videos."""

from __future__ import annotations

import argparse

from livedance.cli.options import (
    add_genre,
    add_model,
    add_quiet,
    add_seed,
    add_size,
    add_span,
    add_temperature,
    add_tempo_follow,
    add_view,
    number_type,
)

FORMATS = ("npz", "json", "csv", "bvh", "glb", "vrma")  # sinks.posefile: poses, then avatar files


def cmd_replay(args: argparse.Namespace) -> int:
    from pathlib import Path

    from livedance.run.replay import find_songs

    songs = find_songs(args.song)
    if len(songs) > 1 or any(Path(s).is_dir() for s in args.song):
        return _replay_batch(args, songs)
    return _replay_one(args, songs[0])


def _replay_one(args: argparse.Namespace, song) -> int:
    from pathlib import Path

    from livedance.errors import ConfigError
    from livedance.model import DEFAULT_MODEL
    from livedance.model.dancer import load_dancer
    from livedance.render.video import check_video_path, even_size
    from livedance.run.hooks import set_genre
    from livedance.run.replay import replay_song, write_outputs
    from livedance.sinks.posefile import check_output_path

    if args.out_dir or args.videos or args.format:
        raise ConfigError("--out-dir, --format and --videos are for several songs; use --out")
    size = even_size(args.size)
    out = Path(args.out) if args.out else None
    video = Path(args.video) if args.video else None
    if out is None and video is None:
        out = Path(song.stem + ".npz")
    if out is not None:
        check_output_path(out)  # fail before the work, not after it
    view = {k: getattr(args, k) for k in ("camera", "trail", "floor", "background")}
    if video is not None:
        check_video_path(video, transparent=view["background"] == "transparent")
    dancer = load_dancer(args.model or DEFAULT_MODEL)
    dancer.temperature = args.temperature
    dancer.tempo_follow = args.tempo_follow
    dancer.fixed_tempo = args.tempo_rate
    set_genre(dancer, args.genre, args.model or DEFAULT_MODEL)
    rep = replay_song(song, dancer, start=args.start, duration=args.duration, seed=args.seed,
                      progress=not args.quiet)  # fmt: skip
    written = write_outputs(rep, dancer, out, video, size, progress=not args.quiet, view=view)
    speed = rep.audio_seconds / max(rep.compute_seconds, 1e-9)
    print(f"{len(rep.poses.poses)} poses for {rep.audio_seconds:.2f} s of {song} "
          f"({speed:.0f}x real time); wrote {', '.join(str(p) for p in written)}")  # fmt: skip
    return 0


def _replay_batch(args: argparse.Namespace, songs) -> int:
    from pathlib import Path

    from livedance.errors import ConfigError, OutputError
    from livedance.model import DEFAULT_MODEL
    from livedance.model.checkpoint import load_checkpoint
    from livedance.model.dancer import load_dancer
    from livedance.render.video import even_size
    from livedance.run.hooks import set_genre
    from livedance.run.replay import replay_many

    if args.out or args.video:
        raise ConfigError("with several songs use --out-dir DIR (and --videos), not --out/--video")
    out_dir = Path(args.out_dir or ".")
    if not out_dir.is_dir():
        raise OutputError(f"output directory {out_dir} does not exist")
    model = args.model or DEFAULT_MODEL
    load_checkpoint(model, reader="numpy")  # an unusable model is one error, not one per song
    if args.genre is not None:  # ... and so is a genre it cannot dance
        set_genre(load_dancer(model), args.genre, model)
    items = replay_many(
        songs, model, out_dir, fmt=args.format or "npz", videos=args.videos,
        size=even_size(args.size), seed=args.seed, temperature=args.temperature,
        tempo_follow=args.tempo_follow, tempo_rate=args.tempo_rate, genre=args.genre, start=args.start, duration=args.duration,
        jobs=args.jobs, progress=not args.quiet,
    )  # fmt: skip
    done = [i for i in items if not i.error]
    audio = sum(i.audio_seconds for i in done)
    print(f"replayed {len(done)} of {len(items)} songs ({audio:.0f} s of music) into {out_dir}")
    failed = [i for i in items if i.error]
    if failed:
        raise OutputError(
            f"{len(failed)} of {len(items)} songs failed: "
            + "; ".join(f"{i.song.name}: {i.error}" for i in failed)
        )
    return 0


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "replay",
        description="Decode SONG (MP3, WAV, FLAC, OGG, M4A ...), run the live feature extractor "
        "and model step over it as fast as the CPU allows, and write the poses (.npz, .json or "
        ".csv; .bvh, .glb or .vrma for an avatar, see docs/avatar.md) and/or a video with the "
        "song's audio. Several songs (or a folder) are replayed "
        "into --out-dir, one pose file per song, --jobs at a time; a song that fails is "
        "reported and the others are still written.",
    )
    p.add_argument("song", nargs="+", help="audio file(s) or folder(s) of audio files")
    add_span(p, "dance")
    add_model(p)
    p.add_argument("--out", help="pose file: .npz, .json, .csv, .bvh, .glb or .vrma (default SONGNAME.npz when "
                   "no --video is given)")  # fmt: skip
    p.add_argument("--video", help="also render an MP4 with the song's audio")
    p.add_argument("--out-dir", metavar="DIR", help="several songs: write SONGNAME.FORMAT here (.)")
    p.add_argument("--format", choices=FORMATS, help="several songs: pose file format (npz)")
    p.add_argument("--videos", action="store_true", help="several songs: also SONGNAME.mp4 each")
    p.add_argument("--jobs", type=number_type("--jobs", lo=1, hi=64, integer=True), default=1,
                   metavar="N", help="several songs: replay N at a time (1)")  # fmt: skip
    add_size(p)
    add_view(p)
    add_seed(p, "the dance's random draws")
    add_temperature(p)
    add_tempo_follow(p)
    add_genre(p)
    add_quiet(p)
    p.set_defaults(func=cmd_replay)
