#!/bin/bash
# The wheels a training call on the device machine installs, without those that only rendering
# and mesh scenes import (glfw, pyopengl for `record`; networkx, shapely for trimesh's paths).
#
#   bash scripts/device_wheels.sh [FROM=.whl] [TO=.whl_device]
#
# Hard-links every wheel of FROM except those into TO (ignored by git; emptied first). A call that
# carries ["TO"] (35 MB) keeps about 5 MB of the 64 MiB a call carries free beside the 26 MB
# working tree: room for an arena bank (4.3 MB), where the whole .whl (44 MB) is over the limit.
# scripts/device_piece.sh installs TO when it holds wheels.
set -eu
FROM=${1:-.whl}; TO=${2:-.whl_device}
die() { echo "device_wheels.sh: $*" >&2; exit 2; }
compgen -G "$FROM/*.whl" > /dev/null || die "no wheels in '$FROM' (bash scripts/download_wheels.sh downloads them)"
[ "$FROM" != "$TO" ] || die "FROM and TO are both '$FROM'; valid: two folders"
mkdir -p "$TO" && rm -f "$TO"/*.whl
n=0
for w in "$FROM"/*.whl; do
  case "$(basename "$w" | tr 'A-Z' 'a-z')" in
    glfw-*|pyopengl-*|networkx-*|shapely-*) continue ;;
  esac
  ln "$w" "$TO/" 2>/dev/null || cp "$w" "$TO/"
  n=$((n + 1))
done
echo "$n wheels in $TO: $(du -sb "$TO" | cut -f1) bytes"
