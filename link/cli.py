"""Process conventions both programs share: one-line errors, exit codes, signal handling."""

from __future__ import annotations

import argparse
import logging
import signal
import sys
from collections.abc import Callable
from typing import NoReturn

EXIT_OK = 0
EXIT_USAGE = 2  # bad flags or parameters
EXIT_LINK = 3  # the peer went silent, a lockstep timeout, a port that cannot be opened
EXIT_INTERRUPTED = 130


class Interrupted(Exception):  # noqa: N818  (a signal, not an error)
    """SIGINT or SIGTERM arrived; raised so that recordings are closed on the way out."""


class PeerLostError(RuntimeError):
    """The other side stopped answering (lockstep timeout, no heartbeat)."""


class OneLineParser(argparse.ArgumentParser):
    """argparse whose errors are one line (`prog: error: ...`) and exit code 2."""

    def error(self, message: str) -> NoReturn:
        self.exit(EXIT_USAGE, f"{self.prog}: error: {message}\n")


def _raise_interrupted(signum: int, frame: object) -> None:
    # Once: a second signal during the clean-up must not cut a recording short.
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    raise Interrupted(signal.Signals(signum).name)


def install_signal_handlers() -> None:
    signal.signal(signal.SIGTERM, _raise_interrupted)
    signal.signal(signal.SIGINT, _raise_interrupted)


def run_main(prog: str, body: Callable[[], int]) -> int:
    """Run a program body; known failures become `prog: error: ...` and an exit code."""
    from link.transport import LinkError

    logging.basicConfig(level=logging.INFO, format=f"{prog}: %(message)s")
    install_signal_handlers()
    try:
        return body()
    except Interrupted as e:
        print(f"{prog}: stopped by {e}", file=sys.stderr)
        return EXIT_INTERRUPTED
    except (LinkError, PeerLostError) as e:
        print(f"{prog}: error: {e}", file=sys.stderr)
        return EXIT_LINK
    except (ValueError, OSError) as e:
        print(f"{prog}: error: {e}", file=sys.stderr)
        return EXIT_USAGE
