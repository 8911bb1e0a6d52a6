"""Draw the arena bank of a training config ahead of training (``env.scene.arena_bank``).

    python -m seanav_jax.experiments.draw_bank --dir .arena_bank --preset fan \\
        --set env.scene.curriculum=false --set env.scene.arena_bank=2048

takes the same config arguments as ``train`` (the bank depends on the scene config) and
writes ``DIR/arena_bank_<B>_<hash>.npz``. A training run started with
``SEANAV_ARENA_BANK_DIR=DIR`` and the same arguments reads it instead of drawing the bank
(2048 arenas took 26 s on one CPU core), so a GPU piece can carry the folder.
"""
from __future__ import annotations

import sys
import time
from pathlib import Path

from seanav_jax.experiments.cli import fail


def main(argv=None) -> int:
    from seanav_jax.experiments.train import build_parser, resolve_config

    p = build_parser()
    p.prog = "python -m seanav_jax.experiments.draw_bank"
    p.description = __doc__.split("\n\n")[0]
    p.add_argument("--dir", default=".arena_bank", help="the folder the bank goes to (default .arena_bank)")
    args = p.parse_args(argv)
    cfg, _ = resolve_config(args)
    sc = cfg.env.scene
    if not sc.arena_bank:
        fail("the config draws no arena bank: add --set env.scene.arena_bank=B (B > 0 arenas)")
    folder = Path(args.dir)
    if folder.exists() and not folder.is_dir():
        fail(f"--dir {folder} is a file; give a folder (created if missing)")
    from seanav_jax.envs import arena_bank

    path = folder / arena_bank.bank_file(sc)
    had = path.exists()
    t0 = time.time()
    try:
        arena_bank.bank_in(sc, str(folder))
    except ValueError as e:  # a file of that name that is no bank
        fail(str(e))
    print(f"{'found' if had else 'wrote'} {path} ({sc.arena_bank} arenas x {sc.arena_bank_trials} trials, "
          f"{sc.arena_bank_mix}; {time.time() - t0:.1f} s); train with {arena_bank.BANK_DIR_ENV}={folder} "
          "and the same config arguments")
    return 0


if __name__ == "__main__":
    sys.exit(main())
