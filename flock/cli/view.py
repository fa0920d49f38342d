"""The typer commands of flock.viz.viewer: parse, validate, call the library."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from flock.cli.common import guarded
from flock.viz.viewer import GRPC_PORT, WEB_PORT, WINDOW_SIZE, show


@guarded
def view_cmd(
    path: Annotated[Path, typer.Argument(help="a Rerun recording (.rrd)", show_default=False)],
    web: Annotated[
        bool, typer.Option("--web", help="serve the web viewer on 127.0.0.1 even when a display is set")
    ] = False,
    port: Annotated[int, typer.Option("--port", min=1, max=65535, help="web viewer port (HTTP)")] = WEB_PORT,
    grpc_port: Annotated[
        int, typer.Option("--grpc-port", min=1, max=65535, help="port of the viewer's data server (gRPC)")
    ] = GRPC_PORT,
    shot: Annotated[
        Path | None,
        typer.Option(
            "--screenshot",
            help="render the viewer into this PNG and exit (under xvfb-run when no display is set)",
        ),
    ] = None,
    window_size: Annotated[
        str, typer.Option("--window-size", help="viewer size for --screenshot, WIDTHxHEIGHT")
    ] = f"{WINDOW_SIZE[0]}x{WINDOW_SIZE[1]}",
    fix: Annotated[
        bool,
        typer.Option("--repair", help="salvage a damaged recording into NAME.repaired.rrd, then view that"),
    ] = False,
) -> None:
    """Open a recording in Rerun: the native viewer with a display, else the web viewer on 127.0.0.1."""
    show(path, web=web, port=port, grpc_port=grpc_port, shot=shot, window_size=window_size, fix=fix)


def register(app: typer.Typer) -> None:
    """Add ``view`` to the CLI."""
    app.command("view")(view_cmd)
