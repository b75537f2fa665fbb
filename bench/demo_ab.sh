#!/usr/bin/env bash
# The README demo timed alternately in another checkout (the code before a change) and this one, each a
# first run (sketchmotion's cache empty), so that the machine's drift falls on both alike.
#
#   bench/demo_ab.sh OTHER_CHECKOUT [PAIRS]      # e.g. a `git worktree add ../before <rev>`
#
# Both run through this checkout's .venv as `python -m sketchmotion_cli` from their own folder, so each
# imports its own sketchmotion (a checkout without the `sketchmotion_cli -> cli` link gets one).
set -euo pipefail
here="$(cd "$(dirname "$0")/.." && pwd)"
other="$(cd "${1:?usage: bench/demo_ab.sh OTHER_CHECKOUT [PAIRS]}" && pwd)"
pairs="${2:-4}"
python="$here/.venv/bin/python"
scratch="$(mktemp -d)"
trap 'rm -rf "$scratch"' EXIT
for checkout in "$other" "$here"; do
  [ -e "$checkout/sketchmotion_cli" ] || ln -s "$checkout/cli" "$checkout/sketchmotion_cli"
done
echo "| pair | $(basename "$other") wall (user, sys) | this checkout wall (user, sys) |"
echo "|---|---|---|"
for pair in $(seq 1 "$pairs"); do
  row="| $pair"
  for checkout in "$other" "$here"; do
    rm -rf "$scratch/run" "$scratch/cache"
    cd "$checkout"
    /usr/bin/time -o "$scratch/time" -f "%e s (%U, %S)" env SKETCHMOTION_CACHE_DIR="$scratch/cache" \
      "$python" -m sketchmotion_cli animate examples/horse.svg "moving right" --model toy \
      -o "$scratch/horse.gif" --run-dir "$scratch/run" > /dev/null 2>&1
    row="$row | $(cat "$scratch/time")"
  done
  echo "$row |"
done
