#!/usr/bin/env bash
# Teach a scoop with the keyboard in the real PyBullet window, the keys sent by xdotool as a person would
# press them (key down, hold, key up), at real-time pacing. Without a DISPLAY it starts Xvfb.
#
#   tools/teach_scoop_xdotool.sh OUT_DIR [PLAN] [-- extra `workbench teleop` options]
#
# TEACH_CLOCK=sim (the default) holds each key until the window's clock (its text, `--hud-file`) has
# advanced by the plan's seconds, as a person watching holds a key until the spoon gets there: on a
# loaded machine the physics runs slower than real time and a wall-clock hold moves the spoon less.
# TEACH_CLOCK=wall holds keys for wall-clock seconds.
#
# Writes OUT_DIR/demos.h5 (the episode), OUT_DIR/log.json (the device log: `--device replay` replays it
# exactly, e.g. with --record for a video), OUT_DIR/teleop.log (the command's output), OUT_DIR/hud.txt
# (the window's status text), OUT_DIR/window_NN.png
# (screenshots of the window every 2 s) and OUT_DIR/timing.txt (wall-clock seconds: the window's start-up,
# the teaching from the first key to ENTER, the whole run). Needs xvfb and xdotool (apt-get install -y
# xvfb xdotool) and Pillow (for the screenshots).
set -euo pipefail
out=${1:?usage: tools/teach_scoop_xdotool.sh OUT_DIR [PLAN] [-- teleop options]}
plan=${2:-$(dirname "$0")/teach_scoop.plan}
shift $(( $# >= 2 ? 2 : 1 ))
[ "${1:-}" = "--" ] && shift
mkdir -p "$out"
if [ -z "${DISPLAY:-}" ]; then
  Xvfb :97 -screen 0 1024x768x24 -nolisten tcp >"$out/xvfb.log" 2>&1 &
  xvfb_pid=$!
  trap 'kill $xvfb_pid 2>/dev/null || true' EXIT
  export DISPLAY=:97
  sleep 1
fi
t0=$(date +%s.%N)
workbench teleop --device keyboard --out "$out/demos.h5" --device-log "$out/log.json" --volume low \
  --max-seconds 60 --hud-file "$out/hud.txt" "$@" >"$out/teleop.log" 2>&1 &
teleop_pid=$!
until grep -q "recording" "$out/teleop.log" 2>/dev/null; do
  kill -0 "$teleop_pid" 2>/dev/null || { cat "$out/teleop.log"; exit 1; }
  sleep 0.2
done
window=$(xdotool search --name "Bullet Physics" | head -1)
xdotool windowfocus "$window" 2>/dev/null || true
sleep 3  # as a person would: look at the window (its first frames) before the first key
python - "$out" <<'PY' &
import sys, time
from PIL import ImageGrab
for k in range(40):  # a screenshot every 2 s while the teaching lasts (stopped by the script below)
    ImageGrab.grab().crop((0, 0, 800, 600)).save(f"{sys.argv[1]}/window_{k:02d}.png")
    time.sleep(2.0)
PY
shots_pid=$!
t1=$(date +%s.%N)
name() { case "$1" in enter) echo Return;; shift) echo Shift_L;; space) echo space;; *) echo "$1";; esac; }
hud_t() { sed -n 's/^t = *\([0-9.]*\) s.*/\1/p' "$out/hud.txt" 2>/dev/null | head -1; }
clock=${TEACH_CLOCK:-sim}
until [ -n "$(hud_t)" ]; do sleep 0.05; done
due=$(hud_t)
hold() {  # $1 seconds: of the window's simulated clock (sim) or of the wall clock (wall)
  if [ "$clock" = wall ]; then sleep "$1"; return; fi
  due=$(awk -v a="$due" -v b="$1" 'BEGIN { printf "%.3f", a + b }')
  until awk -v a="$(hud_t)" -v b="$due" 'BEGIN { exit !(a != "" && a + 0 >= b) }'; do sleep 0.02; done
}
held=""
while read -r keys seconds _; do
  [ -z "$keys" ] || [ "${keys:0:1}" = "#" ] && continue
  wanted=""
  if [ "$keys" != "-" ]; then
    for key in ${keys//+/ }; do
      if [[ "$key" =~ ^[0-9]$ ]]; then xdotool key "$key"; else wanted="$wanted $key"; fi
    done
  fi
  for key in $held; do [[ " $wanted " == *" $key "* ]] || xdotool keyup "$(name "$key")"; done
  for key in $wanted; do [[ " $held " == *" $key "* ]] || xdotool keydown "$(name "$key")"; done
  held=$wanted
  hold "$seconds"
done <"$plan"
for key in $held; do xdotool keyup "$(name "$key")"; done
t2=$(date +%s.%N)
wait "$teleop_pid"
kill "$shots_pid" 2>/dev/null || true
t3=$(date +%s.%N)
python - "$t0" "$t1" "$t2" "$t3" >"$out/timing.txt" <<'PY'
import sys
t0, t1, t2, t3 = map(float, sys.argv[1:])
print(f"window start-up {t1 - t0:.1f} s; teaching (first key to ENTER) {t2 - t1:.1f} s; whole run {t3 - t0:.1f} s")
PY
cat "$out/teleop.log" "$out/timing.txt"
