"""The command line's entry point: Ctrl-C / SIGTERM handling first, then the (heavy) imports, then
mj_saferl.cli.main, so that a signal during start-up also ends with one line and exit code 130.

During the imports a signal only sets a flag (an exception raised inside an extension module's
initialisation would surface as a misleading ImportError); once they are done, a flagged signal ends the
command, and from then on SIGINT / SIGTERM raise KeyboardInterrupt, which cli.main turns into one line.
"""

from __future__ import annotations

import signal
from collections.abc import Callable
import sys

_received: list[int] = []


def _note(signum, frame):
    _received.append(signum)


def _interrupt(signum, frame):
    raise KeyboardInterrupt(f"signal {signum}")


def main(argv: list[str] | None = None) -> int:
    sigint = signal.getsignal(signal.SIGINT)
    catch_int = sigint is signal.default_int_handler  # (left alone when the shell made us ignore it)
    signal.signal(signal.SIGTERM, _note)
    if catch_int:
        signal.signal(signal.SIGINT, _note)
    cli_main: Callable[[list[str] | None], int] | None
    try:
        from .cli import main as cli_main
    except BaseException:
        if not _received:
            raise
        cli_main = None
    finally:
        signal.signal(signal.SIGTERM, _interrupt)
        if catch_int:
            signal.signal(signal.SIGINT, signal.default_int_handler)
    if _received or cli_main is None:
        print("mj-saferl: interrupted during start-up", file=sys.stderr)
        return 130
    return cli_main(argv)
