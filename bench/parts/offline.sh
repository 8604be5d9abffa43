#!/usr/bin/env bash
# bench/parts/offline.sh [--quick] --out DIR: the offline part of scripts/bench (issue 9, item
# 5): closed-loop simulation per step against its arithmetic floor and scipy's dlsim, and
# `imcctl decode`/`replay` of a generated 1-hour log against cantools and python-can.
# Writes DIR/offline.json; the work and what it measures: bench/offline/run.py.
set -euo pipefail
cd "$(dirname "$0")/../.."
exec python3 bench/offline/run.py "$@"
