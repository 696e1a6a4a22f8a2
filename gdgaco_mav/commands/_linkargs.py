"""Arguments and set-up shared by the ``upload`` and ``download`` commands (cheap imports only)."""

from __future__ import annotations

import argparse
import sys


from gdgaco_mav.commands._args import positive


def add_link_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--connect", required=True, metavar="URL",
                   help="tcp:HOST:PORT, tcpin:HOST:PORT, udpin:HOST:PORT, udpout:HOST:PORT or a serial device")
    p.add_argument("--baud", type=int, default=57600, help="serial baud rate (default 57600)")
    p.add_argument("--config", metavar="FILE", help="TOML overriding config/default.toml ([link] section)")
    p.add_argument("--timeout", type=positive("seconds"), default=10.0, metavar="S",
                   help="how long to wait for the vehicle's heartbeat (default 10 s)")


def open_link(args: argparse.Namespace):
    """Load the config, open the link, wait for the heartbeat; returns (link, cfg)."""
    from gdgaco_mav.config import load_config
    from gdgaco_mav.link.connection import MavlinkLink

    cfg = load_config(args.config)
    link = MavlinkLink.open(args.connect, params=cfg.link, baud=args.baud)
    try:
        link.wait_heartbeat(timeout_s=args.timeout)
    except BaseException:
        link.close()
        raise
    return link, cfg


class ProgressLine:
    """``upload: 12/50 items`` rewritten in place on stderr (one final line when not a tty)."""

    def __init__(self, verb: str) -> None:
        self.verb = verb
        self.tty = sys.stderr.isatty()
        self.shown = False

    def __call__(self, p) -> None:
        if self.tty:
            sys.stderr.write(f"\r{self.verb}: {p.done}/{p.total} items")
            sys.stderr.flush()
            self.shown = True
        elif p.total and p.done == p.total:
            sys.stderr.write(f"{self.verb}: {p.done}/{p.total} items\n")

    def end(self) -> None:
        if self.shown:
            sys.stderr.write("\n")
            self.shown = False
