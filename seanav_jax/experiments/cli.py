"""Command-line plumbing shared by the experiments: one-line errors, exit code 2."""
from __future__ import annotations

import argparse
import sys


class ArgumentParser(argparse.ArgumentParser):
    """argparse whose errors are one line (no usage dump) and exit with code 2."""

    def error(self, message):
        sys.stderr.write(f"{self.prog}: error: {message} (see --help)\n")
        sys.exit(2)


def fail(message: str, prog: str | None = None) -> None:
    """Print a one-line error and exit with code 2."""
    name = prog or (sys.argv[0].rsplit("/", 1)[-1] if sys.argv and sys.argv[0] else "seanav_jax")
    sys.stderr.write(f"{name}: error: {' '.join(str(message).split())}\n")
    sys.exit(2)


def parse_list(text: str, valid, flag: str) -> list[str]:
    """Split a comma-separated flag value and check each item against ``valid``."""
    items = [t.strip() for t in text.split(",") if t.strip()]
    bad = [t for t in items if t not in valid]
    if bad or not items:
        fail(f"{flag} {bad[0] if bad else text!r} is not valid; valid: {', '.join(valid)}")
    return items
