#!/bin/sh
# The browser the report tests render in (tests/report/test_report.py): Debian's `chromium` package.
# Does nothing when a Chromium is already on PATH; else installs it with apt-get (as root, or
# through sudo), quietly, and says which version it installed. Any other system: one line that
# says what to install. README command 2 and .ci/run call this first.
set -eu
for exe in chromium chromium-browser google-chrome; do
    if command -v "$exe" >/dev/null 2>&1; then exit 0; fi
done
if ! command -v apt-get >/dev/null 2>&1; then
    echo "tests need Chromium on PATH (chromium or chromium-browser): install it with your system's package manager, then rerun" >&2
    exit 1
fi
if [ "$(id -u)" = 0 ]; then sudo=""; else sudo="sudo"; fi
log="$(mktemp)"
if ! { DEBIAN_FRONTEND=noninteractive $sudo apt-get install -y -qq chromium >"$log" 2>&1 \
       || { DEBIAN_FRONTEND=noninteractive $sudo apt-get update -qq >>"$log" 2>&1 \
            && DEBIAN_FRONTEND=noninteractive $sudo apt-get install -y -qq chromium >>"$log" 2>&1; }; }; then
    cat "$log" >&2
    rm -f "$log"
    echo "tests need Chromium: 'apt-get install chromium' failed (above)" >&2
    exit 1
fi
rm -f "$log"
echo "installed $(chromium --version 2>/dev/null) for the report tests"
