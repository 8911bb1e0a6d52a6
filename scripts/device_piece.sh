#!/bin/bash
# One piece of GPU training for the device machine, whose command is cut at its limit.
#
#   OUT=DIR LIM=SECONDS [RESUME=1] [NOCKPT=1] [WHEELS=DIR] [PART_BYTES=15728640] \
#       bash scripts/device_piece.sh NAME RUN_DIR [train arguments ...]
#
# Installs the wheels in $WHEELS (default: .whl_device if it holds any, else .whl; see
# scripts/device_wheels.sh) into /tmp/site, writes the card's name to $OUT/NAME_gpu.txt, and
# runs `python -m seanav_jax.experiments.train --run-dir RUN_DIR ...` (`--resume RUN_DIR ...`
# with RESUME=1) in the background under `timeout LIM-setup-25` s, its
# output in $OUT/NAME.log. Every 20 s and at the end it packs RUN_DIR without checkpoints into
# $OUT/NAME.tgz, so a call cut at the device's limit still brings back what it had; the log's
# last line reads "rc CODE after SECONDS s". The device returns files up to 16 MiB, so a pack
# larger than PART_BYTES (15 MiB; a wide network's three policies are more) is left as
# $OUT/NAME.tgz.partXX instead: `cat NAME.tgz.part* | tar xzf -` unpacks it. Unless NOCKPT=1,
# the newest checkpoint then goes (ckpt_*.npz and its .json sidecar) to
# $OUT/NAME_ckpt.tar.partXX in parts of PART_BYTES: unpack the run, then
# `cat NAME_ckpt.tar.part* | tar xf -` puts it back under RUN_DIR/checkpoints/, and
# `train --resume RUN_DIR` goes on from it.
set -u
T0=$(date +%s)
die() { echo "device_piece.sh: $*" >&2; exit 2; }
[ $# -ge 2 ] || die "needs NAME RUN_DIR [train arguments]; got $# argument(s)"
[ -n "${OUT:-}" ] && [ -d "$OUT" ] || die "OUT must name an existing folder; got '${OUT:-}'"
[[ "${LIM:-}" =~ ^[0-9]+$ ]] && [ "$LIM" -ge 60 ] || die "LIM must be whole seconds >= 60; got '${LIM:-}'"
NAME=$1; RUN=$2; shift 2
[[ "$NAME" =~ ^[A-Za-z0-9_.-]+$ ]] || die "NAME must be letters, digits, '_', '.', '-'; got '$NAME'"
PART_BYTES=${PART_BYTES:-15728640}
[[ "$PART_BYTES" =~ ^[0-9]+$ ]] && [ "$PART_BYTES" -ge 1024 ] \
  || die "PART_BYTES must be whole bytes >= 1024; got '$PART_BYTES'"

# .whl_device (scripts/device_wheels.sh) when it holds wheels, else .whl.
if [ -z "${WHEELS:-}" ]; then
  if compgen -G ".whl_device/*.whl" > /dev/null; then WHEELS=.whl_device; else WHEELS=.whl; fi
fi
if compgen -G "$WHEELS/*.whl" > /dev/null; then
  python -m pip install -q --no-index --no-deps --target /tmp/site "$WHEELS"/*.whl > "$OUT/${NAME}_pip.log" 2>&1
  export PYTHONPATH=/tmp/site:$PWD${PYTHONPATH:+:$PYTHONPATH}
fi
if command -v nvidia-smi > /dev/null; then
  nvidia-smi --query-gpu=name --format=csv,noheader > "$OUT/${NAME}_gpu.txt" 2>&1
else
  echo "no nvidia-smi" > "$OUT/${NAME}_gpu.txt"
fi

LEFT=$(( LIM - ($(date +%s) - T0) - 25 ))
[ "$LEFT" -gt 0 ] || die "setup left no time under LIM=$LIM"
if [ "${RESUME:-0}" = 1 ]; then ARGS=(--resume "$RUN" "$@"); else ARGS=(--run-dir "$RUN" "$@"); fi
timeout "$LEFT" python -m seanav_jax.experiments.train "${ARGS[@]}" > "$OUT/$NAME.log" 2>&1 &
P=$!
pack() {
  local T="$OUT/$NAME.tgz.tmp"
  [ -d "$RUN" ] && tar czf "$T" --exclude=checkpoints "$RUN" 2>/dev/null || return 0
  rm -f "$OUT/$NAME.tgz" "$OUT/$NAME.tgz.part"*
  if [ "$(stat -c %s "$T")" -gt "$PART_BYTES" ]; then
    split -b "$PART_BYTES" "$T" "$OUT/$NAME.tgz.part" && rm -f "$T"
  else
    mv "$T" "$OUT/$NAME.tgz"
  fi
}
# Sleep in 1 s steps so that a short run is packed as soon as it ends.
while kill -0 $P 2>/dev/null; do
  for _ in $(seq 20); do kill -0 $P 2>/dev/null || break; sleep 1; done
  pack
done
wait $P; RC=$?
pack
echo "rc $RC after $(( $(date +%s) - T0 )) s" >> "$OUT/$NAME.log"
if [ "${NOCKPT:-0}" != 1 ]; then
  C=$(ls "$RUN"/checkpoints/ckpt_*.npz 2>/dev/null | sort | tail -1)
  [ -n "$C" ] && tar cf - "$C" "${C%.npz}.json" | split -b "$PART_BYTES" - "$OUT/${NAME}_ckpt.tar.part"
fi
exit $RC
