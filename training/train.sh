#!/usr/bin/env bash
# Reproduces the default models in models/ from scratch, on the CPU, with fixed seeds:
#   1. a venv at training/.venv with requirements.txt
#   2. six synthetic recordings (seeds 1..6; the demo recording uses seed 7 and is not training data)
#   3. `esd-replay export` of each (mmseg layout + trajectories.json, clips held out for validation)
#   4. train.py: trains both models, exports ONNX, writes the model cards
# Usage: training/train.sh            (ESD_REPLAY=/path/to/esd-replay to skip `cargo build --release`)
# Environment: EPOCHS_TRAJ, EPOCHS_CONF (defaults in train.py), DATA (default training/data),
# OUT (default models/: the committed default models are overwritten).
set -euo pipefail
HERE="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
ROOT="$(cd "$HERE/.." && pwd)"
DATA="${DATA:-$HERE/data}"
VENV="$HERE/.venv"
OUT="${OUT:-$ROOT/models}"

if [ ! -x "$VENV/bin/python" ]; then
    python3 -m venv "$VENV"
    "$VENV/bin/pip" install --upgrade pip
fi
"$VENV/bin/pip" install -q -r "$HERE/requirements.txt"

if [ -z "${ESD_REPLAY:-}" ]; then
    (cd "$ROOT" && cargo build --release --quiet)
    ESD_REPLAY="${CARGO_TARGET_DIR:-$ROOT/target}/release/esd-replay"
fi
echo "esd-replay: $ESD_REPLAY"

# Training data: 6 recordings x 120 s at 1 fps (an annotation every 1 s, so every frame is
# annotated), 650x512 (the 1300x1024 aspect, half size). 12 clips of 10 s per recording.
SEEDS="1 2 3 4 5 6"
FRAMES=120
FPS=1
SIZE=650x512
mkdir -p "$DATA/rec" "$DATA/export"
for s in $SEEDS; do
    rec="$DATA/rec/synth_seed$s.mcap"
    out="$DATA/export/seed$s"
    if [ ! -f "$out/trajectories.json" ]; then
        "$ESD_REPLAY" synth -o "$rec" --frames $FRAMES --fps $FPS --seed "$s" --size $SIZE
        rm -rf "$out"
        "$ESD_REPLAY" export "$rec" --out "$out" --split-by clip --val-fraction 0.2
        # the GT maps rendered at the confidence model's resolution from the scaled annotations
        # (what the Rust eval compares with); train.py reads $out/gt224/<image_timestamp_ns>.png
        "$ESD_REPLAY" gt "$rec" --export "$out/gt224" --resolution 224x224
    fi
done

cd "$HERE"
mkdir -p "$OUT"
"$VENV/bin/python" train.py --data "$DATA/export" --out "$OUT" \
    --trained-on "esd-replay synth --frames $FRAMES --fps $FPS --size $SIZE --seed {$(echo $SEEDS | tr ' ' ,)}; esd-replay export --split-by clip --val-fraction 0.2 and esd-replay gt --resolution 224x224 (per recording)" \
    ${EPOCHS_TRAJ:+--epochs-trajectory $EPOCHS_TRAJ} ${EPOCHS_CONF:+--epochs-confidence $EPOCHS_CONF}
