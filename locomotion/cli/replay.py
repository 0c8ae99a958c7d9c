"""`locomotion replay`: rollout files in the browser, side by side, or as a self-contained HTML replay."""

from __future__ import annotations

import argparse
from pathlib import Path

from locomotion.cli.common import check_output_file, formatter, port
from locomotion.rollout import Rollout

DEFAULT_HOST = "127.0.0.1"  # this machine only, unless --host says otherwise
DEFAULT_PORT = 8080


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "replay",
        help="replay recorded rollouts in the browser",
        formatter_class=formatter(),
        description="Rollouts (from `play --record`) play side by side in one scene, each file offset and "
        "labelled, with a timeline, a robot selector and plots. Ctrl-C stops the server.",
    )
    p.add_argument("files", type=Path, nargs="+", metavar="FILE", help="rollout files (.npz)")
    add_server_options(p)
    p.add_argument(
        "--html", type=Path, metavar="OUT", help="write a self-contained HTML replay to OUT instead"
    )
    p.set_defaults(func=run)


def add_server_options(parser: argparse.ArgumentParser) -> None:
    """--port and --host of the browser viewers (here and in `play --viewer`)."""
    parser.add_argument("--port", type=port, default=DEFAULT_PORT, help="port to serve the viewer on")
    parser.add_argument("--host", default=DEFAULT_HOST, help="address to serve on (0.0.0.0: every interface)")


def run(args: argparse.Namespace) -> None:
    if args.html:
        check_output_file(args.html, ".html")
    rollouts = [Rollout.load(path) for path in args.files]  # a bad file fails before anything starts
    labels = file_labels(args.files)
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
