#!/usr/bin/env bash
# The full physics study on the Ray cluster this machine belongs to (run on its head node;
# see deploy/README.md). Rerunning it resumes from the chunks already finished.
set -euo pipefail
cd "$(dirname "$0")/.."
exec memetic-mj reproduce --backend mujoco --runs 100 --executor ray --ray-address auto --chunk-runs 1 --threads 1 --out results/mujoco-100 "$@"
