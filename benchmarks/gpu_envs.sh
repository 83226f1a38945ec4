#!/usr/bin/env bash
# GPU machine (after .gpu/b/install.sh): env-steps/s of each SPHere task against the number of worlds, one
# process per task so a slow task cannot take the others' time. CSVs go to $OUT (copy into docs/).
# Pour's cup is stepped by MuJoCo-Warp: its wheels (mujoco is 27 MB, too much for bundle b) travel as a third
# bundle, copied to /opt/sphere-gpu/extra by an earlier call, and are installed here.
set -u
OUT=${OUT:-/tmp/out}
if ls /opt/sphere-gpu/extra/*.whl >/dev/null 2>&1 && ! python3 -c "import mujoco_warp" 2>/dev/null; then
  python3 -m pip install -q --no-index --no-deps --no-compile --target /opt/sphere-site /opt/sphere-gpu/extra/*.whl
fi
nvidia-smi --query-gpu=name --format=csv,noheader | tee "$OUT/card.txt"
WORLDS=${WORLDS:-"1 4 16 64 256 1024"}
for task in ${TASKS:-ClothCatch ClothTransport Pour}; do
  timeout "${TASK_TIMEOUT:-150}" python3 benchmarks/bench_envs.py --device cuda:0 --tasks "$task" \
    --worlds $WORLDS --steps "${STEPS:-10}" --warmup 2 --out "$OUT/envs_$task.csv" 2>&1 \
    | grep -v "^Module" | tee "$OUT/envs_$task.txt"
done
