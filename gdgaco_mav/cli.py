"""The ``gdgaco-mav`` command: argument parsing, dispatch, and user-facing errors.

Each sub-command lives in ``gdgaco_mav/commands/<name>.py`` and provides
``add_parser(subparsers)`` (argument definitions only, cheap to import) and
``run(args) -> int``. Whatever a command raises goes through
:func:`gdgaco_mav.errors.user_message`: one line on stderr and the documented exit code (an
unexpected exception is a bug: exit 1, with the traceback only under ``-v``). Library noise
(Python warnings such as numpy's RuntimeWarning, GDAL's CPLE messages through rasterio's
loggers) is logged at debug level, so a user sees one line per problem.
"""

from __future__ import annotations

import argparse
import importlib
import logging
import re
import sys
from collections.abc import Sequence

from gdgaco_mav import __version__
from gdgaco_mav.errors import user_message

#: Sub-commands in the order ``--help`` lists them (module names under gdgaco_mav.commands).
COMMANDS: tuple[str, ...] = ("terrain", "simulate", "plan", "upload", "download", "companion", "experiment")

_NEGATIVE_VALUE = re.compile(r"^-[\d.]")


class _Parser(argparse.ArgumentParser):
    """An ArgumentParser whose errors are one line (no usage dump) with exit code 2."""

    def error(self, message: str) -> None:  # noqa: D401 - argparse API
        self.exit(2, f"{self.prog}: error: {message}\n")


def join_negative_values(argv: Sequence[str]) -> list[str]:
    """Glue ``--opt -33.95,18.88`` into ``--opt=-33.95,18.88``.

    argparse takes a token that starts with ``-`` and is not a plain negative number for an
    option, so southern/western coordinates typed as the user would type them fail without this.
    """
    out: list[str] = []
    for token in argv:
        if (out and _NEGATIVE_VALUE.match(token) and out[-1].startswith("--")
                and "=" not in out[-1] and "," in token):
            out[-1] = f"{out[-1]}={token}"
        else:
            out.append(token)
    return out


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="gdgaco-mav", description=__doc__.splitlines()[0])
    parser.add_argument("--version", action="version", version=f"gdgaco-mav {__version__}")
    parser.add_argument("-v", "--verbose", action="count", default=0, help="more log output (-vv for debug)")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    sub.required = True
    for name in COMMANDS:
        module = importlib.import_module(f"gdgaco_mav.commands.{name}")
        sp = module.add_parser(sub)
        sp.set_defaults(_run=module.run)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the console script; returns the process exit code."""
    args_list = join_negative_values(sys.argv[1:] if argv is None else argv)
    parser = build_parser()
    args = parser.parse_args(args_list)
    level = logging.WARNING - 10 * min(args.verbose, 2)
    logging.basicConfig(level=level, format="%(levelname)s %(name)s: %(message)s", stream=sys.stderr)
    _quiet_library_noise(args.verbose)
    try:
        return int(args._run(args) or 0)
    except BaseException as exc:  # noqa: BLE001 - the one place errors become a line and a code
        if isinstance(exc, SystemExit):
            raise
        line, code = user_message(exc, args.command)
        if code == 1 and args.verbose:
            logging.getLogger("gdgaco_mav").exception("traceback of the bug")
        if line:
            print(line, file=sys.stderr)
        return code


#: loggers of libraries that report through logging what our own error line already says
_NOISY_LOGGERS = ("py.warnings", "rasterio", "rasterio._env", "rasterio._err", "rasterio._base",
                  "rasterio._io", "numba", "matplotlib", "PIL")


def _quiet_library_noise(verbose: int) -> None:
    """Python warnings and GDAL messages go to logging, shown only with ``-v``."""
    logging.captureWarnings(True)
    for name in _NOISY_LOGGERS:
        logging.getLogger(name).setLevel(logging.DEBUG if verbose else logging.ERROR)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
