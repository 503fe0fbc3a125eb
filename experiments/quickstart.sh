#!/usr/bin/env bash
# The quickstart (README, first command): installs the packages, builds momp, renders the
# synth-quickstart corpus, trains a small MOMP text-to-pose model with the paper's BCD
# schedule (configs/quickstart.yaml), tests it and prints where everything is. It exits
# non-zero unless the trained model's dev DTW-MJE (greedy decode, gt timing) is at most 0.8x
# the mean-pose baseline's (`momp test --require-ratio`). About 8 minutes on 2 cores after the
# build; --tiny trains a smaller run in under 2 (what CI runs, as a ctest).
#
#   bash experiments/quickstart.sh [--tiny] [--no-install] [--no-build] [--out DIR]
#
#   --tiny        configs/quickstart_tiny.yaml: fewer sentences, half the widths (CI);
#                 the same check
#   --no-install  skip .ci/install-deps (the packages are there already)
#   --no-build    use an existing build/momp
#   --out DIR     where the corpus and the run go (default: the config's own paths,
#                 runs/quickstart or runs/quickstart-tiny)
#   --momp PATH   the momp program to run (default build/momp; implies --no-build)
set -euo pipefail
cd "$(dirname "$0")/.."

tiny=0 install=1 build=1 out="" momp="build/momp"
while [ $# -gt 0 ]; do
  case "$1" in
    --tiny) tiny=1 ;;
    --no-install) install=0 ;;
    --no-build) build=0 ;;
    --out) out="$2"; shift ;;
    --momp) momp="$2"; build=0; shift ;;
    -h|--help) sed -n '2,18p' "$0"; exit 0 ;;
    *) echo "quickstart: unknown option '$1' (see --help)" >&2; exit 2 ;;
  esac
  shift
done

t0=$(date +%s)
elapsed() { echo $(( $(date +%s) - $1 )); }

if [ $install -eq 1 ]; then
  t=$(date +%s)
  bash .ci/install-deps
  echo "quickstart: packages installed in $(elapsed "$t") s"
fi
if [ $build -eq 1 ]; then
  t=$(date +%s)
  cmake --preset default >/dev/null
  cmake --build build --target momp -j "$(nproc)"
  echo "quickstart: momp built in $(elapsed "$t") s"
fi

config=configs/quickstart.yaml
if [ $tiny -eq 1 ]; then config=configs/quickstart_tiny.yaml; fi
sets=()
if [ -n "$out" ]; then
  sets=(--set "data.train=$out/data/train" --set "data.dev=$out/data/dev" --set "data.test=$out/data/test"
        --set "training.model_dir=$out/run")
else
  out=runs/quickstart  # the configs' own data: and model_dir paths
  if [ $tiny -eq 1 ]; then out=runs/quickstart-tiny; fi
fi

t=$(date +%s)
"$momp" synth "$config" --out "$out/data" --force
echo "quickstart: corpus rendered in $(elapsed "$t") s"

t=$(date +%s)
"$momp" train "$config" "${sets[@]}" --overwrite
echo "quickstart: trained in $(elapsed "$t") s"

t=$(date +%s)
status=0
"$momp" test "$config" "${sets[@]}" --require-ratio 0.8 || status=$?
echo "quickstart: tested in $(elapsed "$t") s"

cat <<EOF

quickstart: done in $(elapsed "$t0") s
  corpus           $out/data/{train,dev,test}.{text,gloss,skels,files,prims}
  run directory    $out/run (config.yaml, vocabularies, checkpoints, validations.jsonl)
  best checkpoint  $out/run/best.ckpt
  test results     $out/run/test_best.json
  dev DTW check    $([ $status -eq 0 ] && echo passed || echo FAILED) (momp test $config --require-ratio 0.8)
EOF
exit $status
