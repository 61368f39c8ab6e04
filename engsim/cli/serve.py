"""``engsim serve``: the local web app (edit a mount layout in the browser, see its modes update as you type)."""

from __future__ import annotations

import sys

from engsim.cli.common import UsageError, add_input, input_path

__all__ = ["register", "run", "DEFAULT_PORT"]

#: the port served unless ``--port`` says otherwise
DEFAULT_PORT = 8765


def register(subparsers):
    """Add ``serve`` and its options to the top parser's ``subparsers``."""
    p = subparsers.add_parser("serve", help="a local web app: edit the layout in the browser, results as you type")
    add_input(p)
    p.add_argument("--port", type=int, default=DEFAULT_PORT,
                   help=f"port to serve on (default {DEFAULT_PORT}; 0: a free port, printed)")
    p.add_argument("--host", default="127.0.0.1",
                   help="address to bind (default 127.0.0.1: this machine only)")
    p.add_argument("--no-browser", action="store_true", help="do not open the page in a browser")
    p.add_argument("--workdir", metavar="DIR", default=None,
                   help="the folder the page may load and save files in (default: the input's folder, for "
                        "--example the current folder)")
    p.set_defaults(func=run)


def _socket(host: str, port: int):
    import socket
    family = socket.AF_INET6 if ":" in host else socket.AF_INET
    sock = socket.socket(family, socket.SOCK_STREAM)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    try:
        sock.bind((host, port))
    except OSError as exc:
        sock.close()
        raise UsageError(f"--host {host} --port {port}: cannot listen there ({exc.strerror or exc}); "
                         "give another --port (0: any free one)") from None
    sock.listen(128)
    sock.set_inheritable(True)
    return sock


def run(args) -> int:
    """Read the input, bind the port, print the address (first line on stdout), open the browser, serve
    until Ctrl-C."""
    import webbrowser

    import uvicorn

    from engsim.web.server import ServeOptions, create_app
    if not 0 <= args.port <= 65535:
        raise UsageError(f"--port must be 0 to 65535, got {args.port}")
    path = input_path(args)
    sock = _socket(args.host, args.port)
    port = sock.getsockname()[1]
    try:
        app = create_app(ServeOptions(input=None if args.example else path, example=args.example, host=args.host,
                                      port=port, workdir=args.workdir))
        shown = f"[{args.host}]" if ":" in args.host else args.host
        url = f"http://{shown}:{port}/?token={app.state.token}"
        sys.stdout.write(f"engsim serve: {url}\n")
        sys.stdout.flush()
        if not args.no_browser:
            webbrowser.open(url)
        config = uvicorn.Config(app, log_level="warning", access_log=False, lifespan="off")
        uvicorn.Server(config).run(sockets=[sock])
    finally:
        sock.close()
    return 0
