#!/usr/bin/env bash
# The quickstart (README, first command): installs the packages, builds momp, renders the
# synth-quickstart corpus, trains a small back-translation evaluator on its ground-truth poses
# (configs/bt_quickstart.yaml) and a small MOMP text-to-pose model with the paper's BCD schedule
# (configs/quickstart.yaml), tests the model (DTW-MJE beside the mean-pose baseline; the
# evaluator's BLEU-1..4, ROUGE-L and WER of the produced poses beside its ground-truth ceiling),
# produces one dev sentence and one with an unknown word (`momp produce`: video, blending plot,
# frame strip) and lists every file it wrote. It exits non-zero unless the model's dev DTW-MJE
# (greedy decode, gt timing) is at most 0.8x the mean-pose baseline's (`momp test
# --require-ratio`, exit 3) and the evaluator's dev ceiling reaches the pose config's
# testing.bt_bleu4_floor (exit 4). README, Quickstart, has the measured times; --tiny is what CI
# runs, as a ctest.
#
#   bash experiments/quickstart.sh [--tiny] [--no-install] [--no-build] [--out DIR]
#                                  [--momp PATH] [--figures DIR]
#
#   --tiny         configs/quickstart_tiny.yaml and configs/bt_quickstart_tiny.yaml: fewer
#                  sentences, narrower models (CI); the same checks
#   --no-install   skip .ci/install-deps (the packages are there already)
#   --no-build     use an existing build/momp
#   --out DIR      where the corpus, both runs and the produced files go (default: the configs'
#                  own paths, runs/quickstart or runs/quickstart-tiny)
#   --momp PATH    the momp program to run (default build/momp; implies --no-build)
#   --figures DIR  also copy the dev sentence's strip.png and alpha.png to
#                  DIR/quickstart_strip.png and DIR/quickstart_alpha.png (the README's images:
#                  `bash experiments/quickstart.sh --no-install --figures docs/images`)
set -euo pipefail
cd "$(dirname "$0")/.."

tiny=0 install=1 build=1 out="" momp="build/momp" figures=""
while [ $# -gt 0 ]; do
  case "$1" in
    --tiny) tiny=1 ;;
    --no-install) install=0 ;;
    --no-build) build=0 ;;
    --out) out="$2"; shift ;;
    --momp) momp="$2"; build=0; shift ;;
    --figures) figures="$2"; shift ;;
    -h|--help) sed -n '2,26p' "$0"; exit 0 ;;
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

config=configs/quickstart.yaml bt_config=configs/bt_quickstart.yaml
if [ $tiny -eq 1 ]; then config=configs/quickstart_tiny.yaml bt_config=configs/bt_quickstart_tiny.yaml; fi
# Both configs read the same corpus. The pose config finds the evaluator through its
# testing.bt_model, which is the evaluator config's training.model_dir (<out>/bt): with --out
# both are set here, like the data paths and the pose run's model_dir.
sets=() bt_sets=()
if [ -n "$out" ]; then
  data_sets=(--set "data.train=$out/data/train" --set "data.dev=$out/data/dev" --set "data.test=$out/data/test")
  sets=("${data_sets[@]}" --set "training.model_dir=$out/run" --set "testing.bt_model=$out/bt")
  bt_sets=("${data_sets[@]}" --set "training.model_dir=$out/bt")
else
  out=runs/quickstart  # the configs' own data:, model_dir and bt_model paths
  if [ $tiny -eq 1 ]; then out=runs/quickstart-tiny; fi
fi

t=$(date +%s)
"$momp" synth "$config" --out "$out/data" --force
echo "quickstart: corpus rendered in $(elapsed "$t") s"

t=$(date +%s)
"$momp" train "$bt_config" "${bt_sets[@]}" --overwrite
echo "quickstart: back-translation evaluator trained in $(elapsed "$t") s"

t=$(date +%s)
"$momp" train "$config" "${sets[@]}" --overwrite
echo "quickstart: trained in $(elapsed "$t") s"

t=$(date +%s)
status=0
"$momp" test "$config" "${sets[@]}" --require-ratio 0.8 2>&1 | tee "$out/test.log" || status=${PIPESTATUS[0]}
echo "quickstart: tested in $(elapsed "$t") s"

# One sentence of the dev split (its first line) and one with a word the corpus never uses.
dev_sentence=$(head -n 1 "$out/data/dev.text")
unknown_sentence="Morgen regnet es in Hamburg"
t=$(date +%s)
"$momp" produce "$config" "${sets[@]}" --text "$dev_sentence" --out "$out/produce-dev"
"$momp" produce "$config" "${sets[@]}" --text "$unknown_sentence" --out "$out/produce-unknown"
echo "quickstart: produced in $(elapsed "$t") s"
if [ -n "$figures" ]; then
  mkdir -p "$figures"
  cp "$out/produce-dev/strip.png" "$figures/quickstart_strip.png"
  cp "$out/produce-dev/alpha.png" "$figures/quickstart_alpha.png"
fi

# The evaluator's lines of momp test's table (dev: the ceiling, then the produced poses).
bt_line() { grep -E "^dev +$1 +BLEU-4" "$out/test.log" | head -n 1 | sed -E "s/^dev +$1 +//" || true; }
verdict() {
  case $status in
    0) echo passed ;;
    3) echo "FAILED: dev DTW above 0.8x the mean-pose baseline's" ;;
    4) echo "FAILED: the evaluator's dev ceiling is below testing.bt_bleu4_floor" ;;
    *) echo "FAILED (momp test exit $status)" ;;
  esac
}
cat <<EOF

quickstart: done in $(elapsed "$t0") s
  corpus             $out/data/{train,dev,test}.{text,gloss,skels,files,prims}
  evaluator run      $out/bt (config.yaml, vocabularies, checkpoints, validations.jsonl)
  run directory      $out/run (config.yaml, vocabularies, checkpoints, validations.jsonl)
  best checkpoint    $out/run/best.ckpt
  test results       $out/run/test_best.json (the table: $out/test.log)
  dev ceiling        $(bt_line 'ground truth \(ceiling\)')
  dev produced, gt   $(bt_line gt)
  dev produced, free $(bt_line free)
  produced           $out/produce-dev: "$dev_sentence"
                     $out/produce-unknown: "$unknown_sentence"
                     (produced.{skels,text,gloss,files}, alpha.csv, alpha.png, produced.mp4, strip.png)
  checks             $(verdict) (momp test $config --require-ratio 0.8)
EOF
if [ -n "$figures" ]; then echo "  figures            $figures/quickstart_strip.png, $figures/quickstart_alpha.png"; fi
echo
echo "every file under $out:"
find "$out" \( -type f -o -type l \) | sort | while read -r f; do
  if [ -L "$f" ]; then printf '  %10s  %s -> %s\n' link "$f" "$(readlink "$f")"; else printf '  %10s  %s\n' "$(stat -c %s "$f")" "$f"; fi
done
exit $status
