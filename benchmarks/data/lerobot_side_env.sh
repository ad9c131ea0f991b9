#!/usr/bin/env bash
# The side environment for the LeRobot checks: the `lerobot` package (0.4.4, the last for
# Python 3.11; it pins torch < 2.11, so it never shares the project's venv) with h5py and
# hdf5plugin; in it, the round trip of our export, and with FIXTURE=1 the test fixture:
#
#   bash benchmarks/data/lerobot_side_env.sh              # venv at ${SIDE:-.venv-lerobot}
#   FIXTURE=1 bash benchmarks/data/lerobot_side_env.sh    # also rewrite tests/fixtures/lerobot-v3
#
# The round trip: a Two-Room file (4 episodes, collector seed 3) exported by
# `qantara export-dataset`, loaded by lerobot's LeRobotDataset (lerobot_roundtrip.py) ->
# ${RESULTS:-results}/data/lerobot-roundtrip.json.
set -euo pipefail
cd "$(dirname "$0")/../.."
SIDE=${SIDE:-.venv-lerobot}
R=${RESULTS:-results}
[ -x "$SIDE/bin/python" ] || python3.11 -m venv "$SIDE"
"$SIDE/bin/pip" install -q "lerobot==0.4.4" "h5py>=3.10" "hdf5plugin>=4"
if [ "${FIXTURE:-0}" = 1 ]; then
  "$SIDE/bin/python" benchmarks/data/lerobot_fixture.py --out tests/fixtures/lerobot-v3
fi
Q=${QANTARA:-.venv/bin/qantara}
TMP=$(mktemp -d)
trap 'rm -rf "$TMP"' EXIT
$Q collect tworoom --episodes 4 --out "$TMP/tworoom.h5" --seed 3 --workers 1
$Q export-dataset "$TMP/tworoom.h5" --format lerobot --out "$TMP/export"
mkdir -p "$R/data"
"$SIDE/bin/python" benchmarks/data/lerobot_roundtrip.py --data "$TMP/tworoom.h5" \
  --export "$TMP/export" --out "$R/data/lerobot-roundtrip.json"
