#!/usr/bin/env bash
# Every GPU figure of BENCHMARKS.md in one go, for a machine with a real GPU.
#
#   benches/gpu_device.sh                 # build here with cargo and run everything
#   benches/gpu_device.sh --prepare DIR   # only build, and copy stripped bench binaries to DIR
#   BENCH_BIN_DIR=DIR benches/gpu_device.sh   # run binaries prepared elsewhere (no cargo,
#                                             # e.g. a machine without registry access)
#
# Environment: SHRINKWRAP_MESHES (folder with igea.ply, default ../shared/meshes),
# SHRINKWRAP_LEVELS (default 7) and SHRINKWRAP_BACKENDS (default gpu,cpu) for the
# end-to-end run. Output: a log on stdout; criterion's figures also under target/criterion
# (or $CRITERION_HOME). Needs a Vulkan (or Metal/DX12) driver for the GPU.
set -euo pipefail
cd "$(dirname "$0")/.."
BENCHES="relax sphere_eval project remesh_million"

if [[ "${1:-}" == "--prepare" ]]; then
  out="${2:?usage: $0 --prepare DIR}"
  mkdir -p "$out"
  cargo bench --no-run --message-format=json $(for b in $BENCHES; do echo --bench "$b"; done) \
    | python3 -c '
import json, sys, shutil, os
out = sys.argv[1]
for line in sys.stdin:
    m = json.loads(line)
    if m.get("reason") == "compiler-artifact" and m.get("executable") and "bench" in m["target"]["kind"]:
        dst = os.path.join(out, m["target"]["name"])
        shutil.copy(m["executable"], dst)
        print("prepared", dst)
' "$out"
  for b in $BENCHES; do strip --strip-debug "$out/$b" 2>/dev/null || true; done
  ls -l "$out"
  exit 0
fi

echo "== machine"
date -u
nproc
(nvidia-smi -L || true) 2>/dev/null
(vulkaninfo --summary 2>/dev/null | grep -E 'deviceName|driverName' || true)

run() {
  local b=$1; shift
  echo "== $b"
  if [[ -n "${BENCH_BIN_DIR:-}" ]]; then
    "$BENCH_BIN_DIR/$b" --bench "$@"
  else
    cargo bench --bench "$b" -- "$@"
  fi
}

for b in relax sphere_eval project; do
  run "$b" --noplot
done
SHRINKWRAP_BACKENDS="${SHRINKWRAP_BACKENDS:-gpu,cpu}" run remesh_million
