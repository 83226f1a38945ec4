#!/usr/bin/env bash
# GPU machine (after .gpu/b/install.sh): env-steps/s of each SPHere task against the number of worlds, one
# process per task so a slow task cannot take the others' time. CSVs go to $OUT (copy into docs/).
# Pour's cup is stepped by MuJoCo-Warp: its wheels (mujoco is 27 MB, too much for bundle b) travel as a third
# bundle, copied to /opt/sphere-gpu/extra by an earlier call, and are installed here. Making it (CPU machine):
#   python -m pip download -q --no-deps --only-binary=:all: --python-version 3.12 --implementation cp \
#     --platform manylinux_2_28_x86_64 --platform manylinux2014_x86_64 -d .gpu/c \
#     mujoco==3.17.0 mujoco-warp==3.17.0 absl-py etils cloudpickle farama-notifications glfw
# GPU calls: carry .gpu/a `bash .gpu/a/stage.sh`; carry .gpu/c `mkdir -p /opt/sphere-gpu/extra &&
# cp .gpu/c/*.whl /opt/sphere-gpu/extra/`; carry .gpu/b `source .gpu/b/install.sh && bash benchmarks/gpu_envs.sh`.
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
