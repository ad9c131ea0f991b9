#!/usr/bin/env bash
# Suite cells one after another (one heavy job at a time), skipping every cell whose
# evaluation JSON already exists; a cell cut off by the end of a session resumes from its
# last training checkpoint when the queue is started again.
#
#   bash benchmarks/suite/suite_queue.sh tworoom:22 tworoom:33 pusht:22 cube:11:lewm
#
# A cell is ENV:SEED[:MODEL]; STEPS (default 5000) and suite_run.sh's variables pass through
# (VARIANT=NAME TRAIN_ARGS=... queues a recipe's cells, skipped by their own names).
# RUN_CELL replaces the command a cell runs (the tests use it to record the order).
# To stop after the cell now running, create the file STOP_FILE (default runs/suite-queue.stop):
# the queue checks it before each cell, removes it and exits, so nothing is cut off half-way.
set -euo pipefail
cd "$(dirname "$0")/../.."
stop=${STOP_FILE:-runs/suite-queue.stop}
for cell in "$@"; do
  IFS=: read -r env seed model <<< "$cell"
  model=${model:-qantara}
  # the cell's name as suite_run.sh makes it (VARIANT and TRAIN_POLICY included)
  out=$(RESULT_PATH_ONLY=1 bash benchmarks/suite/suite_run.sh "$env" "$seed" "${STEPS:-5000}" "$model")
  if [ -f "$out" ]; then
    echo "skip $cell: $out exists" >&2
    continue
  fi
  if [ -f "$stop" ]; then
    rm -f "$stop"
    echo "stop before $cell: $stop was present (removed it)" >&2
    exit 0
  fi
  echo "run $cell ($(date -u +%H:%M))" >&2
  ${RUN_CELL:-bash benchmarks/suite/suite_run.sh} "$env" "$seed" "${STEPS:-5000}" "$model"
done
