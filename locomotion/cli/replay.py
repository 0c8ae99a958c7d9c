"""`locomotion replay`: rollout files in the browser, side by side, as a self-contained HTML replay,
or as a video (MP4 or GIF)."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import TYPE_CHECKING

from locomotion.cli.common import add_server_options, check_output_file, formatter, positive_float
from locomotion.errors import UserInputError

if TYPE_CHECKING:
    from locomotion.rollout import Rollout


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "replay",
        help="replay recorded rollouts in the browser, or render them to a video",
        formatter_class=formatter(),
        description="Rollouts (from `play --record`) play side by side in one scene, each file offset and "
        "labelled, with a timeline, a robot selector and plots. Ctrl-C stops the server. With --video, "
        "each file is a panel of the video instead, side by side on one clock.",
    )
    p.add_argument("files", type=Path, nargs="+", metavar="FILE", help="rollout files (.npz)")
    add_server_options(p)
    p.add_argument(
        "--html", type=Path, metavar="OUT", help="write a self-contained HTML replay to OUT instead"
    )
    add_video_options(p)
    p.set_defaults(func=run)


def add_video_options(parser: argparse.ArgumentParser) -> None:
    """--video and its settings (here and in `play`)."""
    video = parser.add_argument_group(
        "video",
        "MuJoCo's offscreen renderer (MUJOCO_GL: egl with an NVIDIA driver, else osmesa, from Debian's "
        "libosmesa6); files are written by imageio and imageio-ffmpeg: pip install 'locomotion[video]'",
    )
    video.add_argument("--video", type=Path, metavar="OUT", help="write a video to OUT (.mp4 or .gif)")
    video.add_argument(
        "--resolution", type=resolution, default=(640, 360), metavar="WxH", help="pixels per panel"
    )
    video.add_argument("--fps", type=positive_float, help="frames per second (default: the policy rate)")
    video.add_argument(
        "--robot", type=non_negative, default=0, help="the robot the camera follows (in every file)"
    )


def resolution(text: str) -> tuple[int, int]:
    width, _, height = text.partition("x")
    sizes = [int(n) for n in (width, height) if n.isdigit()]
    if len(sizes) != 2 or not all(n >= 16 and n % 2 == 0 for n in sizes):
        raise argparse.ArgumentTypeError(
            f"must be WIDTHxHEIGHT, even numbers >= 16 (e.g. 640x360), got {text!r}"
        )
    return sizes[0], sizes[1]


def non_negative(text: str) -> int:
    value = int(text)
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be >= 0, got {value}")
    return value


def prepare_video(args: argparse.Namespace) -> None:
    """Before anything imports mujoco or any work starts: the video's path and packages, and the
    OpenGL the renderer will use."""
    from locomotion.offscreen import choose_gl

    choose_gl()
    from locomotion.video import check_renderer, check_video_path

    check_video_path(args.video)
    check_output_file(args.video, args.video.suffix)
    check_renderer()


def render_video(rollouts: list[Rollout], labels: list[str], args: argparse.Namespace) -> None:
    from locomotion.video import VideoSettings, write_video

    width, height = args.resolution
    settings = VideoSettings(width, height, args.fps, args.robot)
    frames = write_video(rollouts, labels, args.video, settings)
    print(f"wrote {args.video}  ({frames} frames of {width * len(rollouts)}x{height})")


def run(args: argparse.Namespace) -> None:
    if args.html and args.video:
        raise UserInputError("give --html or --video, not both")
    if args.html:
        check_output_file(args.html, ".html")
    if args.video:
        prepare_video(args)
    from locomotion.rollout import Rollout

    rollouts = [Rollout.load(path) for path in args.files]  # a bad file fails before anything starts
    labels = file_labels(args.files)
    if args.video:
        render_video(rollouts, labels, args)
        return
    # viser and trimesh take about a second to import: only the commands that serve pay for them.
    from locomotion.viewer.replay import ReplayViewer, write_html
    from locomotion.viewer.server import start_server

    if args.html:
        write_html(rollouts, labels, args.html)
        print(f"wrote {args.html}")
        return
    server = start_server(args.host, args.port)
    try:
        print(f"replay {len(rollouts)} file(s) at http://{args.host}:{server.get_port()}  (Ctrl-C stops)")
        ReplayViewer(rollouts, labels, server).run()
    finally:
        server.stop()


def file_labels(paths: list[Path]) -> list[str]:
    """Each file's name without its suffix; numbered where two names are the same."""
    stems = [p.stem for p in paths]
    return [f"{i + 1}: {stem}" if stems.count(stem) > 1 else stem for i, stem in enumerate(stems)]
