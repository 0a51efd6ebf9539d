#!/usr/bin/env bash
# The checks for a machine with a CUDA GPU, about 10 minutes, from the repository root after `make test`:
#   1. the tests marked gpu (a whole training run that evaluates and resumes on cuda, the world model, the policy);
#   2. the epoch profile on cuda, fp32, bf16 and fp32 with the compiled acting step (benchmarks/epoch_profile.py,
#      their epochs interleaved), on the same warm machine;
#   3. the projected wall time of Experiment 1 (30 robots x 60,000 epochs) with one robot per process on every core;
#   4. the world-model update of 1, 10 and 30 robots stacked under torch.vmap against the same updates one by one
#      (benchmarks/vmap_update_speed.py): whether a population in one process would pay on this GPU.
# Population training (many robots in one process) is not built yet, so population_speed is not part of it.
#   bash benchmarks/gpu_check.sh [OUT_DIR]
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PYTHON:-.venv/bin/python}
PY="$(cd "$(dirname "$PY")" && pwd)/$(basename "$PY")"  # absolute, the venv's link kept (not realpath)
OUT=${1:-gpu_check}
mkdir -p "$OUT"
OUT=$(cd "$OUT" && pwd)
nvidia-smi --query-gpu=name,memory.total --format=csv,noheader | tee "$OUT/gpu.txt"
timeout 300 "$PY" -m pytest -q -m gpu -p no:cacheprovider 2>&1 | tee "$OUT/gpu_tests.txt"
(cd benchmarks && timeout 300 "$PY" epoch_profile.py --device cuda --threads 2 --epochs 30 --profiled 5 \
    --precision fp32 bf16 --compile-policy --json "$OUT/profile.json") 2>&1 | grep -v INFO | tee "$OUT/profile.txt"
"$PY" - "$OUT" <<'PYEOF'
import json, os, sys
out = sys.argv[1]
cores = os.cpu_count() or 1
for p in json.load(open(os.path.join(out, "profile.json")))["runs"]:
    setup = p["setup"]
    hours = 30 * 60_000 * p["epoch_s"] / min(cores, 30) / 3600
    print(f"Experiment 1 ({setup}): 30 robots x 60,000 epochs at {p['epoch_s']:.3f} s/epoch, "
          f"{min(cores, 30)} processes at once (no slow-down from sharing assumed): {hours:.1f} h")
PYEOF
(cd benchmarks && timeout 240 "$PY" vmap_update_speed.py --device cuda --threads 2 --robots 1 10 30 --repeats 3) \
    2>&1 | grep -v Warning | tee "$OUT/vmap_update_speed.txt"
