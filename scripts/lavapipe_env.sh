# Sourced by scripts/test.sh and scripts/demo.sh: VKPOSE_LAVAPIPE=system (the default: the system's Mesa, 22.3 on
# Debian 12) or backports (Mesa 25 from scripts/install_backports_lavapipe.sh) sets VK_ICD_FILENAMES to that
# lavapipe, unless VK_ICD_FILENAMES is set already.
case "${VKPOSE_LAVAPIPE:-system}" in
  system) vkpose_icd=/usr/share/vulkan/icd.d/lvp_icd.x86_64.json ;;
  backports) vkpose_icd=/opt/vkpose/lavapipe-backports/lvp_icd.json ;;
  *) echo "VKPOSE_LAVAPIPE must be 'system' or 'backports', got '$VKPOSE_LAVAPIPE'" >&2; exit 2 ;;
esac
if [ -z "${VK_ICD_FILENAMES:-}" ]; then
  [ -f "$vkpose_icd" ] || { echo "$vkpose_icd is missing (scripts/install_backports_lavapipe.sh installs Mesa 25's)" >&2; exit 2; }
  export VK_ICD_FILENAMES=$vkpose_icd
fi
