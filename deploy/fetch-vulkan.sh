#!/usr/bin/env bash
# Makes this machine able to run the learner's wgpu backend (`learner.device = "wgpu"`): a
# Vulkan loader and a Vulkan driver. Where no GPU driver is installed, Mesa's lavapipe (a
# Vulkan device on the CPU: slow, but the same API and kernels) comes from Debian's
# `mesa-vulkan-drivers` and `libvulkan1` through apt-get when they are missing. Prints the
# Vulkan drivers' manifests (ICD files) it finds.
set -euo pipefail
root="$(cd "$(dirname "$0")/.." && pwd)"
# shellcheck source=deploy/wheel-file.sh
source "$root/deploy/wheel-file.sh"

icds() { ls /usr/share/vulkan/icd.d/*.json /etc/vulkan/icd.d/*.json 2>/dev/null || true; }
# The cache listing read whole, not piped into `grep -q` (which, under pipefail, can fail
# the pipe by closing it early).
loader() {
    local libs
    libs="$({ ldconfig -p || /sbin/ldconfig -p; } 2>/dev/null)"
    [[ "$libs" == *libvulkan.so.1* ]]
}

if ! loader || [[ -z "$(icds)" ]]; then
    if command -v apt-get >/dev/null && [[ "$(id -u)" == 0 ]]; then
        echo "installing a Vulkan loader and Mesa's drivers (apt-get) for the wgpu learner" >&2
        { apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq libvulkan1 mesa-vulkan-drivers; } >/dev/null 2>&1 ||
            fail "apt-get could not install libvulkan1 and mesa-vulkan-drivers; connect this machine to Debian's package archive or install a Vulkan driver yourself"
    else
        fail "the wgpu learner needs a Vulkan loader and driver; install them (Debian: apt-get install libvulkan1 mesa-vulkan-drivers) and run this again"
    fi
fi
loader || fail "libvulkan.so.1 is still missing after the install; install a Vulkan loader (Debian: libvulkan1)"
icds
