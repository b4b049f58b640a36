#!/usr/bin/env bash
# Install the Debian packages usdface needs (at run time, a C compiler to
# build its two compiled loops, fonts for the studio's words in the scripts
# DejaVu lacks: Devanagari, Thai, Ethiopic and more (Noto), CJK (WenQuanYi);
# and Node.js for the test tools), only those missing.
# Idempotent: a second run installs nothing. Without apt-get or root it names
# the missing packages and exits non-zero so the caller can stop early.
set -euo pipefail

packages=(espeak-ng libespeak-ng1 flite libllvm19 ffmpeg pocketsphinx-testdata chromium fonts-noto-core fonts-wqy-microhei gcc libc6-dev)

missing=()
for pkg in "${packages[@]}"; do
    if ! dpkg-query -W -f='${Status}' "$pkg" 2>/dev/null | grep -q "install ok installed"; then
        missing+=("$pkg")
    fi
done

# Node.js with npm, for the test tools (tests/node): any install that provides npm will do.
if ! command -v npm >/dev/null 2>&1; then
    missing+=(nodejs npm)
fi

if [ ${#missing[@]} -eq 0 ]; then
    echo "system packages: all present (${packages[*]})"
    exit 0
fi

if ! command -v apt-get >/dev/null 2>&1; then
    echo "system packages missing and apt-get is not available: ${missing[*]}" >&2
    echo "install them with your system's package manager, then run this again." >&2
    exit 1
fi

sudo_cmd=()
if [ "$(id -u)" -ne 0 ]; then
    if command -v sudo >/dev/null 2>&1; then
        sudo_cmd=(sudo)
    else
        echo "system packages missing and not running as root: ${missing[*]}" >&2
        echo "run: apt-get install -y ${missing[*]}" >&2
        exit 1
    fi
fi

echo "system packages: installing ${missing[*]}"
export DEBIAN_FRONTEND=noninteractive
"${sudo_cmd[@]}" apt-get update -qq
"${sudo_cmd[@]}" apt-get install -y -qq --no-install-recommends "${missing[@]}"
