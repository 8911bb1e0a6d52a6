#!/bin/bash
# Downloads the wheels the GPU image lacks (its Python 3.12, x86-64) into DIR, ignored by git:
# mujoco, mujoco-mjx and brax at pyproject.toml's pins, brax's own needs that the image does not
# hold, and trimesh, mcap and tensorboardX with the packages only rendering and mesh scenes use.
#
#   bash scripts/download_wheels.sh [DIR=.whl]        DRY=1 prints the pip commands instead
#
# Then `bash scripts/device_wheels.sh DIR` links the training subset that a call carries. A wheel
# of a pinned package at another version already in DIR is an error: two versions of one
# package stop the whole install on the device machine.
set -eu
DIR=${1:-.whl}
die() { echo "download_wheels.sh: $*" >&2; exit 2; }
PINNED=(mujoco==3.17.0 mujoco-mjx==3.17.0 brax==0.14.2)
OTHERS=(ml-collections jaxopt trimesh mcap tensorboardx glfw pyopengl shapely networkx)

for spec in "${PINNED[@]}"; do
  name=${spec%%==*}; version=${spec##*==}
  # wheel file names spell the project with '_' (mujoco_mjx-3.17.0-...)
  for w in "$DIR"/"${name//-/_}"-*.whl; do
    [ -e "$w" ] || continue
    have=$(basename "$w" | cut -d- -f2)
    [ "$have" = "$version" ] || die "'$w' is $name $have, not the pinned $version; remove it (two versions stop the install)"
  done
done

PLATFORMS=(--platform manylinux_2_28_x86_64 --platform manylinux_2_27_x86_64
           --platform manylinux_2_17_x86_64 --platform manylinux2014_x86_64 --platform any)
[ "${DRY:-0}" = 1 ] || mkdir -p "$DIR"
for spec in "${PINNED[@]}" "${OTHERS[@]}"; do
  cmd=(python3 -m pip download -q --no-deps --only-binary=:all: --python-version 3.12
       --implementation cp "${PLATFORMS[@]}" -d "$DIR" "$spec")
  if [ "${DRY:-0}" = 1 ]; then echo "${cmd[*]}"; else "${cmd[@]}"; fi
done
[ "${DRY:-0}" = 1 ] || echo "$(compgen -G "$DIR/*.whl" | wc -l) wheels in $DIR: $(du -sb "$DIR" | cut -f1) bytes"
