#!/usr/bin/env bash
# One GPU call for everything (issue 18): every speed figure of docs/performance.md in one 10-minute call, the
# most important first, each part under its own `timeout` (and all of them under one wall budget, TOTAL), each
# result kept as soon as it exists. Parts, in order:
#   cube_wcsph, cube_dfsph, cube_pcisph  the 125k Cube, every neighbour variant (hashgrid sorted cells tiles),
#                                        graph-captured, kernel profile
#   scaling_small, scaling_large         Cube WCSPH, best variant of cube_wcsph, 10k .. 8M particles
#   long                                 Cube 125k WCSPH, best variant: up to 1e5 substeps, count and divergence
#   spheric2                             SPHERIC Test 2 at the peers' dp = 0.01 m (675,400 fluid particles)
#   waterfall, bunny                     seed sizes (20k), captured where the stepper allows (else uncaptured)
#   envs_ClothCatch, envs_ClothTransport, envs_Pour   env-steps/s at 1/16/256/1024 worlds
#   cloth                                benchmarks/bench_cloth.py (SolverClothXPBD, SolverXPBD, SolverVBD drape)
#   convergence                          issue 17: the dam break, WCSPH on noslip, 8192 .. 131072 particles
#   accuracy_mpm                         issue 17: the dam break, DFSPH and Newton's SolverImplicitMPM, same run
#   spheric2_validation                  SPHERIC Test 2 against the MARIN experiment (DFSPH, 6 s), two resolutions
#   buoyancy_refine                      issue 17: the buoyancy sweep's six boxes at 8, 12 and 16 particles per
#                                        box height, started on the surface; needs MuJoCo (.gpu/c)
#   buoyancy_starts_refine               the start band (0.5 below, at, 0.5 above the draft) at 8 and 12 per box height
# A part that fails (an option or scene that no longer exists) is logged and the next one runs.
#
# Kernels compiled ahead (the eleventh session's H100 spent every part's timeout before a line came back, most
# likely compiling): Warp's NVRTC runs without a GPU, so on the CPU machine
#   SMOKE=1 SCALE=40 TOTAL=30000 PY="python3 benchmarks/warp_aot.py --cache .gpu/d/warp --" bash benchmarks/gpu_all.sh
#   mkdir -p .gpu/k && tar cJf .gpu/k/warpcache.tar.xz --exclude='*.cu' --exclude='*_p[0-9]*_t[0-9]*' -C .gpu/d warp
# runs every part tiny on the CPU and writes the sm_90 CUBIN of each module it loaded (PARTS="warm" alone covers
# the Cube, Waterfall and Bunny: 19 modules, ~18 min on 2 cores, 1.2 MB packed); the call with carry [".gpu/b",
# ".gpu/k"] and `mkdir -p /opt/sphere-gpu/warpcache && tar xJf .gpu/k/warpcache.tar.xz -C
# /opt/sphere-gpu/warpcache --strip-components=1` before install.sh puts them where this script points
# WARP_CACHE_PATH (and then
# runs every part through `warp_aot.py --use-cubin`, so that Warp loads CUBIN, not PTX). The log
# counts, per part, the modules Warp loaded "(cached)" and those it "(compiled)".
#
# Results: only 8 files come back from $OUT, so every part writes under $WORK (default /tmp/gpu_all) and the
# whole of $WORK is re-packed into $OUT/results.tgz after each part and every 30 s; $OUT/gpu_all.log is the log
# (start, end, exit status and last lines of each part). Then, on the CPU machine:
#   mkdir -p docs/gpu/DATE_CARD && tar xzf results.tgz -C docs/gpu/DATE_CARD
#   python benchmarks/perf_report.py docs/gpu/DATE_CARD
#
# Calls (session checkout root; the machine goes cold ~30 s after a call, so make them one after the other):
#   1. carry [".gpu/a"]:  bash .gpu/a/stage.sh && mkdir -p /opt/sphere-gpu/extra
#   2. carry [".gpu/c"]:  python3 -m pip install -q --no-index --no-deps --no-compile --target /opt/sphere-site \
#                           .gpu/c/*.whl        (or: cp .gpu/c/*.whl /opt/sphere-gpu/extra/; installed below)
#   3. carry [".gpu/b"]:  source .gpu/b/install.sh && bash benchmarks/gpu_all.sh
# Bundles (CPU machine, project root): `../shared/gpu/pack.sh gymnasium` writes .gpu/a and .gpu/b (pack.sh stops
# at an extra that is neither installed nor pinned: fetch such a wheel into .gpu/b/wheels by hand, e.g.
# farama-notifications==0.0.4, which gymnasium needs); .gpu/c (usd-core for the USD scenes, the Cube included,
# and MuJoCo for Pour, ~59 MB):
#   python3 -m pip download -q --no-deps --only-binary=:all: --python-version 3.12 --implementation cp \
#     --platform manylinux_2_28_x86_64 --platform manylinux2014_x86_64 -d .gpu/c usd-core==26.8 \
#     newton-usd-schemas==0.6.0 mujoco==3.17.0 mujoco-warp==3.17.0 glfw importlib-resources
# Again on a machine already set up: export PYTHONPATH=/opt/sphere-site:$PWD; PARTS="long spheric2" bash ...
#
# CPU check with tiny sizes (no GPU): SMOKE=1 SCALE=10 TOTAL=5000 bash benchmarks/gpu_all.sh   (device cpu)
# Knobs: PARTS (names above, in the order given), TOTAL (wall budget in s, default 540), SCALE (x each part's
# timeout), DEVICE, OUT, WORK.
set -u
SMOKE=${SMOKE:-0}
OUT=${OUT:-/tmp/gpu_all_out}
WORK=${WORK:-/tmp/gpu_all}
TOTAL=${TOTAL:-540}
SCALE=${SCALE:-1}  # multiplies every part's timeout (SMOKE on a slow CPU: 10)
PY=${PY:-python3}  # every part's interpreter (the AOT precompile wraps it: see "Kernels compiled ahead" above)
RESERVE=8  # seconds kept back at the end for the last packing
ALL="warm cube_wcsph cube_dfsph cube_pcisph scaling_small scaling_large long warm_more spheric2 waterfall bunny \
envs_ClothCatch envs_ClothTransport envs_Pour cloth convergence accuracy_mpm spheric2_validation buoyancy_refine \
buoyancy_starts_refine"
PARTS=${PARTS:-$ALL}
ROOT=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
cd "$ROOT"
export PYTHONUNBUFFERED=1
if [ -z "${WARP_CACHE_PATH:-}" ] && [ -d /opt/sphere-gpu/warpcache ]; then  # the precompiled CUBINs
  export WARP_CACHE_PATH=/opt/sphere-gpu/warpcache
  [ "$PY" = python3 ] && PY="python3 benchmarks/warp_aot.py --use-cubin --"
fi
export MUJOCO_GL=${MUJOCO_GL:-disable}  # no rendering: MuJoCo steps the Pour cup only
[ -n "${PYTHONPATH:-}" ] && export PYTHONPATH="$ROOT:$ROOT/envs:$PYTHONPATH" || export PYTHONPATH="$ROOT:$ROOT/envs"
START=$(date +%s)
mkdir -p "$OUT" "$WORK"
LOG=$OUT/gpu_all.log
: > "$LOG"
log() { echo "[$(( $(date +%s) - START ))s] $*" | tee -a "$LOG"; }

if [ "$SMOKE" = 1 ]; then
  DEV=${DEVICE:-cpu}
  CUBE_N=1000; CUBE_FRAMES=1; WARMUP=2; SMALL="1000 3000"; LARGE="8000"; LONG_N=1000; LONG_STEPS=300
  LONG_S=15; SPH2_N=4000; SEED_N=1500; SEED_FRAMES=2; WORLDS="1 2"; ENV_STEPS=2; CLOTH_FRAMES=3
  CONV_N="512 1152"; ACC_N="512"; S2_N="1000"; S2_T=0.2; BUOY_S="0.02"; BUOY_T=0.2; BUOY_D="470"
else
  DEV=${DEVICE:-cuda:0}
  CUBE_N=125000; CUBE_FRAMES=10; WARMUP=3; SMALL="10000 30000 100000 300000"; LARGE="1000000 3000000 8000000"
  LONG_N=125000; LONG_STEPS=100000; LONG_S=${LONG_S:-75}; SPH2_N=675400; SEED_N=20000; SEED_FRAMES=30
  WORLDS=${WORLDS:-"1 16 256 1024"}; ENV_STEPS=10; CLOTH_FRAMES=120
  CONV_N=${CONV_N:-"8192 18432 32768 73728 131072"}; ACC_N=${ACC_N:-"2048 8192 32768"}
  S2_N=${S2_N:-"100000 400000"}; S2_T=6
  BUOY_S=${BUOY_S:-"0.01 0.006666666666666667 0.005"}; BUOY_T=2; BUOY_D=${BUOY_D:-"150 310 470 630 790 950"}
fi

pack() {  # $WORK -> $OUT/results.tgz, atomically
  local tmp="$OUT/.results.$BASHPID.tgz"
  tar czf "$tmp" -C "$WORK" . 2>/dev/null && mv -f "$tmp" "$OUT/results.tgz" || rm -f "$tmp"
}
( while sleep 30; do pack; done ) &
PACKER=$!
trap 'kill $PACKER 2>/dev/null; pack' EXIT

part() {  # part NAME SECONDS COMMAND...: run under timeout (cut to the budget left), log, pack
  local name=$1 want=$2; shift 2
  local left=$(( TOTAL - ($(date +%s) - START) - RESERVE ))
  want=$(( want * SCALE ))
  local t=$(( want < left ? want : left ))
  if (( t < 12 )); then log "$name: SKIPPED (${left}s of the budget left)"; echo "$name skipped" >> "$WORK/status.txt"; return; fi
  log "$name: start, timeout ${t}s: $*"
  local t0 rc
  t0=$(date +%s)
  timeout -k 5 "$t" "$@" > "$WORK/$name.txt" 2>&1
  rc=$?
  local note=""; [ $rc = 124 ] || [ $rc = 137 ] && note=" (TIMED OUT: partial results kept)"
  log "$name: rc=$rc after $(( $(date +%s) - t0 ))s$note"
  echo "$name rc=$rc wall=$(( $(date +%s) - t0 ))s timeout=${t}s$note" >> "$WORK/status.txt"
  log "$name: modules $(grep -c '(cached)' "$WORK/$name.txt") cached, $(grep -c '(compiled)' "$WORK/$name.txt") compiled"
  grep -v -e '^Module ' -e 'Warp DeprecationWarning' "$WORK/$name.txt" | tail -n 6 | sed "s/^/    | /" | tee -a "$LOG"
  pack
}

want() { [[ " $PARTS " == *" $1 "* ]]; }

best_variant() {  # the fastest WCSPH variant of cube_wcsph (fallback cells, then hashgrid)
  python3 - "$WORK/cube_wcsph/performance.json" <<'EOF' 2>/dev/null || echo cells
import json, sys
rs = [r for r in json.load(open(sys.argv[1])) if "failure" not in r and r.get("method") == "wcsph"]
print(max(rs, key=lambda r: r["steps_per_second"])["variant"].split("+")[0] if rs else "cells")
EOF
}

# environment: the extra wheels (usd-core for the USD scenes, MuJoCo for Pour) if staged and not yet installed
if ls /opt/sphere-gpu/extra/*.whl >/dev/null 2>&1 && ! python3 -c "import pxr, mujoco_warp" 2>/dev/null; then
  python3 -m pip install -q --no-index --no-deps --no-compile --target /opt/sphere-site /opt/sphere-gpu/extra/*.whl \
    2>&1 | tail -3 | tee -a "$LOG"
fi
{
  nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv,noheader 2>/dev/null || echo "no GPU (device $DEV)"
  python3 - <<'EOF' 2>&1 | grep -v -e "^Warp CUDA" -e "^Module"
import importlib
for name in ("warp", "newton", "pxr", "mujoco", "mujoco_warp", "gymnasium"):
    try:
        m = importlib.import_module(name)
        print(name, getattr(m, "__version__", "ok"))
    except Exception as e:  # noqa: BLE001
        print(name, "MISSING:", type(e).__name__, e)
EOF
  cat COMMIT 2>/dev/null || git log -1 --format="commit %H %s" 2>/dev/null || echo "commit: (no git)"
} > "$WORK/card.txt"
cat "$WORK/card.txt" | tee -a "$LOG"
log "device $DEV, SMOKE=$SMOKE, budget ${TOTAL}s, kernel cache ${WARP_CACHE_PATH:-(default)}, parts: $PARTS"

B="$PY -m sphere_newton.cli bench performance --device $DEV"
for name in $PARTS; do
  case $name in
    warm)  # each scene once, tiny (the sizes of SMOKE), so that every module is loaded before the timed parts
      part "${name}_perf" 150 $B --verbose --out "$WORK/$name/perf" --scenes cube waterfall bunny --methods wcsph dfsph pcisph \
        --variants hashgrid sorted cells tiles --particles 1000 --frames 1 --warmup 1 ;;
    warm_more)  # the same for the other parts' scenes (envs, cloth, the dam break, SPHERIC Test 2, buoyancy)
      name=warm  # its parts are named and filed as the warm-up's (warm_*, under $WORK/warm)
      part "${name}_spheric2" 40 $B --verbose --out "$WORK/$name/spheric2" --scenes spheric2 --methods wcsph dfsph \
        --variants hashgrid --particles 4000 --frames 1 --warmup 1 --frame-dt 0.002
      part "${name}_envs" 90 $PY benchmarks/bench_envs.py --device "$DEV" --tasks ClothCatch ClothTransport Pour \
        --worlds 1 2 --steps 2 --warmup 1 --out "$WORK/$name/envs.csv"
      part "${name}_cloth" 60 $PY benchmarks/bench_cloth.py --device "$DEV" --frames 3 --out "$WORK/$name/cloth.md"
      part "${name}_accuracy" 90 $PY -m sphere_newton.cli bench accuracy --verbose --device "$DEV" --cases dambreak \
        --methods wcsph dfsph newton_mpm --particles 512 --out "$WORK/$name/accuracy"
      part "${name}_convergence" 60 $PY -m sphere_newton.cli bench convergence --verbose --device "$DEV" \
        --boundary noslip --particles 512 --out "$WORK/$name/convergence"
      part "${name}_buoyancy" 60 $PY benchmarks/buoyancy_sweep.py --device "$DEV" --skip-rulers --densities 470 \
        --spacings 0.02 --duration 0.05 --out "$WORK/$name/buoyancy.csv" ;;
    cube_wcsph|cube_dfsph|cube_pcisph)
      m=${name#cube_}; t=115; [ "$m" != wcsph ] && t=60  # 4 variants
      part "$name" $t $B --out "$WORK/$name" --methods "$m" --variants hashgrid sorted cells tiles --particles $CUBE_N \
        --frames $CUBE_FRAMES --warmup $WARMUP --profile ;;
    scaling_small)
      part "$name" 45 $B --out "$WORK/$name" --methods wcsph --variants "$(best_variant)" --particles $SMALL \
        --frames 5 --warmup 2 ;;
    scaling_large)
      part "$name" 80 $B --out "$WORK/$name" --methods wcsph --variants "$(best_variant)" --particles $LARGE \
        --frames 3 --warmup 2 --frame-dt 0.002 ;;
    long)
      part "$name" $(( LONG_S + 30 )) $PY benchmarks/bench_long.py --device "$DEV" --scene cube \
        --particles $LONG_N --method wcsph --variant "$(best_variant)" --steps $LONG_STEPS --seconds $LONG_S \
        --out "$WORK/long/long.json" ;;
    spheric2)
      v=$(best_variant); vs="$v"; [ "$v" != hashgrid ] && vs="$v hashgrid"
      part "$name" 60 $B --out "$WORK/$name" --scenes spheric2 --methods wcsph --variants $vs --particles $SPH2_N \
        --frames 4 --warmup 2 --frame-dt 0.002 ;;
    waterfall)
      part "$name" 35 $B --out "$WORK/$name" --scenes waterfall --methods wcsph --variants hashgrid \
        --particles $SEED_N --frames $SEED_FRAMES --warmup 5 ;;
    bunny)
      part "$name" 40 $B --out "$WORK/$name" --scenes bunny --methods dfsph --variants hashgrid \
        --particles $SEED_N --frames $SEED_FRAMES --warmup 5 ;;
    envs_*)
      mkdir -p "$WORK/envs"
      part "$name" 35 $PY benchmarks/bench_envs.py --device "$DEV" --tasks "${name#envs_}" --worlds $WORLDS \
        --steps $ENV_STEPS --warmup 2 --out "$WORK/envs/$name.csv" ;;
    cloth)
      part "$name" 30 $PY benchmarks/bench_cloth.py --device "$DEV" --frames $CLOTH_FRAMES \
        --out "$WORK/cloth_bench.md" ;;
    convergence)
      part "$name" 240 $PY -m sphere_newton.cli bench convergence --device "$DEV" --boundary noslip \
        --particles $CONV_N --out "$WORK/$name" ;;
    accuracy_mpm)
      part "$name" 240 $PY -m sphere_newton.cli bench accuracy --device "$DEV" --cases dambreak \
        --methods dfsph newton_mpm --particles $ACC_N --out "$WORK/$name" ;;
    spheric2_validation)
      part "$name" 200 $PY benchmarks/validate_spheric2.py --device "$DEV" --particles $S2_N --duration $S2_T \
        --out "$WORK/$name" ;;
    buoyancy_refine)  # one process per spacing, so a slow fine spacing cannot take the coarse ones' rows
      mkdir -p "$WORK/$name"
      for sp in $BUOY_S; do
        part "${name}_$sp" 120 $PY benchmarks/buoyancy_sweep.py --device "$DEV" --skip-rulers \
          --densities $BUOY_D --spacings "$sp" --duration $BUOY_T --out "$WORK/$name/buoyancy_sweep_$sp.csv"
      done ;;
    buoyancy_starts_refine)
      mkdir -p "$WORK/$name"
      for sp in $(echo $BUOY_S | cut -d" " -f1-2); do
        part "${name}_$sp" 120 $PY benchmarks/buoyancy_sweep.py --device "$DEV" --skip-rulers \
          --densities 150 470 790 --spacings "$sp" --starts -0.5 0 0.5 --duration $BUOY_T \
          --out "$WORK/$name/buoyancy_starts_$sp.csv"
      done ;;
    *) log "$name: unknown part (known: $ALL)" ;;
  esac
done
log "done in $(( $(date +%s) - START ))s"
