#!/usr/bin/env bash
# Installs lavapipe from Debian's <codename>-backports (Mesa 25 on bookworm) into /opt/vkpose/lavapipe-backports,
# beside the system's Mesa, with its own ICD file there: the loader does not find it by itself, so every Vulkan
# program (vkpose too) keeps the system's driver unless told otherwise (VK_ICD_FILENAMES=<prefix>/lvp_icd.json,
# or VKPOSE_LAVAPIPE=backports for scripts/test.sh and scripts/demo.sh). The archive's address is taken from the
# machine's own apt sources. The libdrm it needs is upgraded from backports (backwards compatible with the
# system's Mesa). Idempotent: once installed, a second run only checks. VKPOSE_BACKPORTS_LAVAPIPE=0 skips it.
set -euo pipefail
[ "${VKPOSE_BACKPORTS_LAVAPIPE:-1}" = "0" ] && { echo "lavapipe-backports: skipped (VKPOSE_BACKPORTS_LAVAPIPE=0)"; exit 0; }

prefix=/opt/vkpose/lavapipe-backports
icd=$prefix/lvp_icd.json
if [ -f "$prefix/version" ] && [ -f "$icd" ]; then
  echo "lavapipe-backports: Mesa $(cat "$prefix/version") present ($icd)"
  exit 0
fi
SUDO=""
[ "$(id -u)" -ne 0 ] && SUDO="sudo"
export DEBIAN_FRONTEND=noninteractive

. /etc/os-release
codename=${VERSION_CODENAME:?"/etc/os-release names no VERSION_CODENAME"}
suite="$codename-backports"
list=/etc/apt/sources.list.d/vkpose-backports.sources
if [ ! -f "$list" ]; then
  # The URI that serves "<codename> main" in the existing sources, deb822 (*.sources) or one-line (*.list).
  uri=$(cat /etc/apt/sources.list.d/*.sources 2>/dev/null | awk -v s="$codename" '
        /^URIs:/ {u=$2} /^Suites:/ {for (i = 2; i <= NF; ++i) if ($i == s) ok=1}
        /^$/ {if (ok && u != "") {print u; exit} ok=0; u=""}
        END {if (ok && u != "") print u}' | head -n1)
  if [ -z "$uri" ]; then
    uri=$(cat /etc/apt/sources.list /etc/apt/sources.list.d/*.list 2>/dev/null |
          awk -v s="$codename" '$1 == "deb" { for (i = 2; i <= NF; ++i) if ($i !~ /^\[/ && $i ~ /:\/\//) { if ($(i+1) == s) print $i; break } }' |
          head -n1)
  fi
  [ -n "$uri" ] || { echo "lavapipe-backports: no apt source serves '$codename'; cannot derive the backports address" >&2; exit 1; }
  keyring=/usr/share/keyrings/debian-archive-keyring.gpg
  printf 'Types: deb\nURIs: %s\nSuites: %s\nComponents: main\nSigned-By: %s\n' "$uri" "$suite" "$keyring" |
    $SUDO tee "$list" > /dev/null
  echo "lavapipe-backports: added $suite from $uri ($list)"
fi
$SUDO apt-get update -o Dir::Etc::sourcelist="$list" -o Dir::Etc::sourceparts=- -o APT::Get::List-Cleanup=0 > /dev/null

version=$(apt-cache madison mesa-vulkan-drivers | awk -v s="$suite" '$0 ~ s {print $3; exit}')
[ -n "$version" ] || { echo "lavapipe-backports: $suite has no mesa-vulkan-drivers" >&2; exit 1; }
# The libdrm versions this Mesa names, from backports (the system's Mesa runs on them too).
drm=$(apt-cache show "mesa-vulkan-drivers=$version" | awk -F': ' '/^Depends:/ {print $2; exit}' | tr ',' '\n' |
      awk '$1 ~ /^libdrm/ {print $1}' | sort -u | tr '\n' ' ')
if [ -n "$drm" ]; then
  # shellcheck disable=SC2086
  $SUDO apt-get install -y --no-install-recommends -t "$suite" $drm > /dev/null
fi
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
(cd "$work" && apt-get download "mesa-vulkan-drivers=$version" > /dev/null 2>&1) ||
  { echo "lavapipe-backports: downloading mesa-vulkan-drivers $version failed" >&2; exit 1; }
dpkg-deb -x "$work"/mesa-vulkan-drivers_*.deb "$work/root"
lib=$(cd "$work/root" && find . -name libvulkan_lvp.so | head -n1)
[ -n "$lib" ] || { echo "lavapipe-backports: the package holds no libvulkan_lvp.so" >&2; exit 1; }
api=$(awk -F'"' '/api_version/ {print $4}' "$work/root/usr/share/vulkan/icd.d/lvp_icd.json")
$SUDO mkdir -p "$prefix"
$SUDO install -m 0644 "$work/root/$lib" "$prefix/libvulkan_lvp.so"
echo "$version" | $SUDO tee "$prefix/version" > /dev/null
printf '{"file_format_version": "1.0.0", "ICD": {"library_path": "%s", "api_version": "%s"}}\n' \
  "$prefix/libvulkan_lvp.so" "$api" | $SUDO tee "$icd" > /dev/null
echo "lavapipe-backports: Mesa $version installed in $prefix; VK_ICD_FILENAMES=$icd selects it"
