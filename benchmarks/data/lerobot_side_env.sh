#!/usr/bin/env bash
# The side environment for the LeRobot checks: the `lerobot` package (0.4.4, the last for
# Python 3.11; it pins torch < 2.11, so it never shares the project's venv) with h5py and
# hdf5plugin. Then, in it, the fixture the tests read and the round trip of our export:
#
#   bash benchmarks/data/lerobot_side_env.sh            # venv at ${SIDE:-.venv-lerobot}
#
# makes tests/fixtures/lerobot-v3/ (lerobot_fixture.py) and results/data/lerobot-roundtrip.json
# (lerobot_roundtrip.py on a Two-Room export: 4 episodes collected with seed 3).
set -euo pipefail
cd "$(dirname "$0")/../.."
SIDE=${SIDE:-.venv-lerobot}
[ -x "$SIDE/bin/python" ] || python3.11 -m venv "$SIDE"
"$SIDE/bin/pip" install -q "lerobot==0.4.4" "h5py>=3.10" "hdf5plugin>=4"
"$SIDE/bin/python" benchmarks/data/lerobot_fixture.py --out tests/fixtures/lerobot-v3
Q=${QANTARA:-.venv/bin/qantara}
TMP=$(mktemp -d)
trap 'rm -rf "$TMP"' EXIT
$Q collect tworoom --episodes 4 --out "$TMP/tworoom.h5" --seed 3 --workers 1
$Q export-dataset "$TMP/tworoom.h5" --format lerobot --out "$TMP/export"
"$SIDE/bin/python" benchmarks/data/lerobot_roundtrip.py --data "$TMP/tworoom.h5" \
  --export "$TMP/export" --out results/data/lerobot-roundtrip.json
