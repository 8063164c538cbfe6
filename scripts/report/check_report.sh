#!/usr/bin/env bash
# Opens a report in a real browser (headless Chromium from Debian) and checks it as a reader
# would see it: the page loads, every image in it loads and decodes, the browser shows as many
# plots as the generator wrote (figures.json, whose axes make_report.py has checked for labels
# with units), and a screenshot of the page is left beside it (screenshot.png) to look at.
#
#   scripts/report/check_report.sh reports/report [--no-screenshot]
set -euo pipefail
dir=${1:?usage: check_report.sh REPORT_DIR [--no-screenshot]}
screenshot=1
[ "${2:-}" = "--no-screenshot" ] && screenshot=0
page="$(cd "$dir" && pwd)/index.html"
[ -f "$page" ] || { echo "check_report: no $page" >&2; exit 1; }
browser=$(command -v chromium || command -v chromium-browser || true)
[ -n "$browser" ] || { echo "check_report: chromium is missing (scripts/install-deps.sh installs it)" >&2; exit 1; }

flags=(--headless --no-sandbox --disable-gpu --disable-background-networking --disable-dev-shm-usage
       --no-first-run --hide-scrollbars --virtual-time-budget=10000)
dom=$(timeout 120 "$browser" "${flags[@]}" --dump-dom "file://$page" 2>/dev/null)
images=$(grep -o 'data-images="[0-9]*"' <<<"$dom" | grep -o '[0-9]*' || true)
broken=$(grep -o 'data-broken-images="[0-9]*"' <<<"$dom" | grep -o '[0-9]*' || true)
expected=$(/usr/bin/python3 -c 'import json,sys; print(len(json.load(open(sys.argv[1]))))' "$dir/figures.json")
if [ -z "$images" ]; then
  echo "check_report: the page did not finish loading in the browser" >&2; exit 1
fi
if [ "$broken" != 0 ] || [ "$images" != "$expected" ]; then
  echo "check_report: the browser shows $images images, $broken broken; the generator wrote $expected" >&2
  exit 1
fi
# A screenshot as tall as the page, to look at.
[ "$screenshot" = 1 ] && timeout 120 "$browser" "${flags[@]}" --window-size=1280,9000 --screenshot="$(cd "$dir" && pwd)/screenshot.png" \
  "file://$page" >/dev/null 2>&1 || true
shot=""
[ "$screenshot" = 1 ] && shot="; screenshot in $dir/screenshot.png"
echo "check_report: $images plots load in $("$browser" --version 2>/dev/null | head -1)$shot"
