"""The command line's entry point: SIGTERM handling first, then the (heavy) imports, then mj_saferl.cli.main,
so that Ctrl-C or SIGTERM during start-up also ends with one line and exit code 130."""
from __future__ import annotations

import signal
import sys


def _interrupt(signum, frame):
    raise KeyboardInterrupt(f"signal {signum}")


def main(argv: list[str] | None = None) -> int:
    signal.signal(signal.SIGTERM, _interrupt)
    try:
        from .cli import main as cli_main
    except KeyboardInterrupt:
        print("mj-saferl: interrupted during start-up", file=sys.stderr)
        return 130
    return cli_main(argv)
