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


def add_policy_seed_flag(p: argparse.ArgumentParser, verb: str) -> None:
    """``--policy-seed K`` (default None): run the policy file's training seed K alone."""
    p.add_argument("--policy-seed", type=int, default=None, metavar="K",
                   help=f"{verb} the file's training seed K alone on every evaluation seed (default: evaluation "
                        "seed i takes training seed i mod the file's seeds)")


def add_first_seed_flag(p: argparse.ArgumentParser) -> None:
    """``--first-seed N`` (default 0): the sweep's evaluation seeds are N .. N + --seeds - 1."""
    p.add_argument("--first-seed", type=int, default=0, metavar="N",
                   help="the first evaluation seed (default 0): seeds N .. N + --seeds - 1 draw the arenas "
                        "(seed s from 1000 + s), and the i-th of them takes training seed i mod the file's "
                        "seeds; a sweep apart from the one that picked a policy")


def first_seed_error(value: int) -> str | None:
    """None for a valid --first-seed (a whole number >= 0), else the one-line error."""
    return None if value >= 0 else f"--first-seed {value} is not an evaluation seed; valid: a whole number >= 0"


def load_policy_or_fail(path, policy_seed: int | None = None):
    """``io.policy.load_policy(path)`` -> (params, cfg, provenance), with a one-line error
    (exit 2) for a bad file or a ``--policy-seed`` that the file does not hold."""
    import jax

    from seanav_jax.io.policy import PolicyFileError, load_policy

    try:
        params, cfg, prov = load_policy(path)
    except PolicyFileError as e:
        fail(str(e))
    n = jax.tree.leaves(params)[0].shape[0]
    if policy_seed is not None and not 0 <= policy_seed < n:
        fail(f"--policy-seed {policy_seed}: {path} holds {n} seeds (valid: 0 to {n - 1})")
    return params, cfg, prov


def load_policy_seeds_or_fail(path, policy_seed: int | None = None):
    """``load_policy_or_fail``, with the params cut to training seed ``policy_seed`` (leaves
    (1, ...)) when one is given, as ``--policy-seed`` asks; all seeds (S, ...) otherwise."""
    from seanav_jax.io.policy import one_policy_seed

    params, cfg, prov = load_policy_or_fail(path, policy_seed)
    return (params if policy_seed is None else one_policy_seed(params, policy_seed)), cfg, prov
