#!/usr/bin/env bash
# `pip install .` without extras, in a fresh venv: qantara imports, no simulator is
# installed, and Two-Room runs end to end (collect, train, eval). Writes
# results/install/core-install.json (the eval result of that venv, whose provenance lists the
# packages it had). About 3 minutes, most of it pip.
set -euo pipefail
cd "$(dirname "$0")/../.."
V=$(mktemp -d)/venv
W=$(mktemp -d)
python3.11 -m venv "$V"
"$V/bin/pip" install -q torch==2.13.0   # the machine's CPU wheel (see README: CUDA machines)
"$V/bin/pip" install -q .
rm -rf build   # what setuptools leaves in the source tree
"$V/bin/python" - <<'PY'
import importlib.util as u
missing = [m for m in ("pymunk", "mujoco", "dm_control", "ogbench") if u.find_spec(m)]
assert not missing, f"installed without extras, yet present: {missing}"
PY
(cd "$W" && "$V/bin/qantara" collect tworoom --episodes 30 --out d.h5 --seed 1 --workers 1 \
  && "$V/bin/qantara" train --data d.h5 --out run --steps 20 --train.batch_size 16 \
       --train.ckpt_every 10 \
  && "$V/bin/qantara" eval --checkpoint run --data d.h5 --paradigm bc --episodes 3 \
       --latency-episodes 0 --out eval.json)
R=${RESULTS:-results}
COMMIT=$(git rev-parse HEAD)
DIRTY=$([ -n "$(git status --porcelain --untracked-files=no)" ] && echo yes || echo no)
mkdir -p "$R/install"
"$V/bin/python" -c "
import json, sys
d = json.load(open('$W/eval.json'))
d['what'] = 'pip install . (no extras) in a fresh venv: collect, train 20 steps, eval BC'
# a non-editable install cannot see the checkout's git: name the commit it was built from
p = d.setdefault('provenance', {})
p['git_commit'], p['git_dirty'] = '$COMMIT', '$DIRTY' == 'yes'
json.dump(d, open('$R/install/core-install.json', 'w'), indent=1)
"
echo "core install: OK ($R/install/core-install.json)"
