#!/usr/bin/env bash
# `--preset recommended` is the design `imcctl tune` picks under the rule README "Recommended
# design" states: the thesis's noise limit (amplification <= 20), an absolute noise gain of at
# most 4 (one speed quantum's command step inside the envelope's rate limit), phase margin >=
# 45 deg, gain margin >= 6 dB (or none), stable over `imcctl robust`'s default set, objective
# load IAE, the default grid and refinement. Runs the release imcctl (the full search takes about 1.5 s there,
# over a minute in a debug build). Fails, naming both, when the tuner and the preset part ways:
# then either the preset or the tuner changed, and README "Recommended design" with it.
set -euo pipefail
cd "$(dirname "$0")/../.."
cargo build -q --release --bin imcctl
target=$(cargo metadata --no-deps --format-version 1 |
    sed -n 's/.*"target_directory":"\([^"]*\)".*/\1/p')
imcctl=${target}/release/imcctl
tmp=$(mktemp -d "${TMPDIR:-/tmp}/imcd-preset-pick.XXXXXX")
trap 'rm -rf "$tmp"' EXIT

"$imcctl" tune --max-noise-amplification 20 --min-phase-margin 45 --min-gain-margin-db 6 \
    --max-noise-gain 4 --robust --objective load-iae --json >"$tmp/tune.json"
"$imcctl" design --preset recommended --json >"$tmp/design.json"

python3 - "$tmp/tune.json" "$tmp/design.json" <<'PY'
import json, sys
tune = json.load(open(sys.argv[1]))
design = json.load(open(sys.argv[2]))
pick = tune["front"][tune["pick"]]
spec = design["spec"]
got = {"lambda": spec["lambda"], "lambda_d": spec["lambda_d"], "qd_order": spec["qd_order"],
       "cancel": spec["cancel"], "structure": spec["structure"], "model": spec["model"]}
want = {"lambda": pick["lambda_s"], "lambda_d": pick["lambda_d_s"], "qd_order": pick["qd_order"],
        "cancel": pick["cancel"], "structure": tune["base"]["structure"],
        "model": tune["base"]["model"]}
if got != want:
    print(f"preset_pick: FAIL: --preset recommended is {got}, the tuner picks {want}",
          file=sys.stderr)
    sys.exit(1)
if design["validation"]["stable"] is not True:
    print("preset_pick: FAIL: the recommended design is not stable", file=sys.stderr)
    sys.exit(1)
print(f"preset_pick: 1 passed, 0 failed (lambda {got['lambda']} s, lambda_d {got['lambda_d']} s, "
      f"Q_D order {got['qd_order']}, cancel {got['cancel']}; noise gain "
      f"{pick['noise_gain_peak']:.3f}, IAE after the load {pick['iae_after_load']:.4f} m)")
PY
