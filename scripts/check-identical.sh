#!/usr/bin/env bash
# Byte-for-byte comparison of two lidar-georef binaries' outputs.
#
#   scripts/check-identical.sh BASE_BINARY NEW_BINARY [WORK_DIR]
#
# Both binaries convert and decode the same inputs (simulated once, by
# BASE): the short VLP-16 drive to LAS and LAZ with its trajectory CSV,
# the LUX street drive from `lidar.idc` and from the session (LAS and LAZ,
# its sensor clock and its clock synchronised to the host, `time.lidar =
# "host"`), `decode` of tests/fixtures/vlp16_room.pcap and of the LUX
# `.idc`. Every cloud and CSV must be identical (`cmp`), and every `--json`
# summary identical but for its timing keys (elapsed_s, points_per_s).
# Exits 0 when all are, 1 otherwise; prints one line per comparison.
set -euo pipefail

base=$(realpath "$1")
new=$(realpath "$2")
work=${3:-$(mktemp -d /tmp/check-identical.XXXXXX)}
root=$(cd "$(dirname "$0")/.." && pwd)
mkdir -p "$work"
work=$(realpath "$work")

drive=$work/drive
lux=$work/lux
if [ ! -f "$drive/session.mcap" ]; then
  "$base" simulate "$root/tests/fixtures/scenes/short_straight.toml" -o "$drive" >/dev/null
fi
if [ ! -f "$lux/session.mcap" ]; then
  "$base" simulate "$root/tests/fixtures/scenes/lux_street.toml" -o "$lux" >/dev/null
fi
sed 's/lidar = "gps"/lidar = "host"/' "$lux/rig_lux.toml" >"$lux/rig_lux_host.toml"

# jobs_for BINARY DIR: every job of BINARY, outputs and JSON summaries into DIR.
jobs_for() {
  local bin=$1 out=$2
  mkdir -p "$out"
  "$bin" convert --rig "$drive/rig.toml" --session "$drive/session.mcap" -o "$out/drive.las" \
    --trajectory-out "$out/drive_las.csv" --json >"$out/drive_las.json"
  "$bin" convert --rig "$drive/rig.toml" --session "$drive/session.mcap" -o "$out/drive.laz" \
    --trajectory-out "$out/drive_laz.csv" --json >"$out/drive_laz.json"
  "$bin" convert --rig "$lux/rig_lux.toml" --lidar "$lux/lidar.idc" --imu "$lux/imu.mip" \
    --gnss "$lux/gnss.sbp" -o "$out/lux_idc.las" --trajectory-out "$out/lux_idc.csv" \
    --json >"$out/lux_idc.json"
  "$bin" convert --rig "$lux/rig_lux.toml" --session "$lux/session.mcap" -o "$out/lux_session.las" \
    --json >"$out/lux_session.json"
  "$bin" convert --rig "$lux/rig_lux.toml" --session "$lux/session.mcap" -o "$out/lux_session.laz" \
    --json >"$out/lux_session_laz.json"
  "$bin" convert --rig "$lux/rig_lux_host.toml" --session "$lux/session.mcap" \
    -o "$out/lux_host.las" --json >"$out/lux_host.json"
  "$bin" decode "$root/tests/fixtures/vlp16_room.pcap" -o "$out/room.las" --json >"$out/room.json"
  "$bin" decode "$lux/lidar.idc" -o "$out/lux_decode.las" --json >"$out/lux_decode.json"
}

jobs_for "$base" "$work/base"
jobs_for "$new" "$work/new"

status=0
for f in "$work/base"/*; do
  name=$(basename "$f")
  other=$work/new/$name
  case $name in
  *.json)
    if python3 - "$f" "$other" <<'EOF'; then
import json, sys
def load(p):
    text = open(p).read().replace(sys.argv[1].rsplit("/", 2)[0] + "/base", "OUT").replace(sys.argv[2].rsplit("/", 2)[0] + "/new", "OUT")
    v = json.loads(text)
    for k in ("elapsed_s", "points_per_s"):
        v.pop(k, None)
    return v
sys.exit(0 if load(sys.argv[1]) == load(sys.argv[2]) else 1)
EOF
      echo "identical  $name (but timing)"
    else
      echo "DIFFERENT  $name"
      status=1
    fi
    ;;
  *)
    if cmp -s "$f" "$other"; then
      echo "identical  $name ($(stat -c %s "$f") bytes)"
    else
      echo "DIFFERENT  $name"
      status=1
    fi
    ;;
  esac
done
exit $status
