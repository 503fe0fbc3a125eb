#!/usr/bin/env bash
# Peak memory of the streaming PT loader: writes a ~1 GB train.skels (plus line-parallel .text,
# .gloss, .files and a small dev/test) under a temp directory, runs `momp data` on it under
# /usr/bin/time -v, and compares the peak RSS with the size of the floats the loader keeps
# (frames x 151 x 4 bytes). The text is about 2.3x the floats, so a loader that held a whole
# file, or even all lines of text, would show it. Not part of CI (it takes a minute or two).
#
#   experiments/data/check_loader_memory.sh [MOMP_BINARY] [SIZE_MB]
#     MOMP_BINARY  default: build/momp
#     SIZE_MB      size of train.skels, default 1024
#   KEEP=1 keeps the generated corpus; MOMP_MEM_DIR picks its directory (default: mktemp -d).
set -euo pipefail

momp=${1:-build/momp}
size_mb=${2:-1024}
[[ -x "$momp" ]] || { echo "no momp binary at '$momp' (pass it as the first argument)" >&2; exit 2; }
[[ -x /usr/bin/time ]] || { echo "needs /usr/bin/time (Debian package 'time')" >&2; exit 2; }
dir=${MOMP_MEM_DIR:-$(mktemp -d /tmp/momp_mem.XXXXXX)}
mkdir -p "$dir"
[[ "${KEEP:-0}" == 1 ]] || trap 'rm -rf "$dir"' EXIT

# One block of 64 sequences, 60..250 frames each, in the PT text format (5 decimals for the
# joints, 4 for the counter round(t/N, 4), the neck exactly 0). A smooth random walk per joint.
awk -v seed=27 -v out="$dir/block" 'BEGIN {
  srand(seed);
  for (s = 0; s < 64; ++s) {
    n = 60 + int(rand() * 191);
    for (j = 0; j < 150; ++j) p[j] = (rand() - 0.5) * 0.6;
    for (t = 0; t < n; ++t) {
      for (j = 0; j < 150; ++j) {
        if (j >= 3 && j < 6) v = 0; else { p[j] += (rand() - 0.5) * 0.01; v = p[j]; }
        printf "%.5f ", v > (out ".skels");
      }
      printf "%.4f%s", int(t / n * 10000 + 0.5) / 10000, (t + 1 < n ? " " : "\n") > (out ".skels");
    }
    print "und nun die wettervorhersage für morgen ." > (out ".text");
    print "JETZT WETTER MORGEN" > (out ".gloss");
    print "train/synthetic-" s > (out ".files");
  }
}'

block_bytes=$(stat -c %s "$dir/block.skels")
copies=$(( (size_mb * 1024 * 1024 + block_bytes - 1) / block_bytes ))
for ext in skels text gloss files; do
  : > "$dir/train.$ext"
  for ((i = 0; i < copies; ++i)); do cat "$dir/block.$ext" >> "$dir/train.$ext"; done
  cp "$dir/block.$ext" "$dir/dev.$ext"
  cp "$dir/block.$ext" "$dir/test.$ext"
done
cat > "$dir/mem.yaml" <<EOF
data:
  src: text
  train: $dir/train
  dev: $dir/dev
  test: $dir/test
  max_sent_length: 300
EOF

skels_bytes=$(stat -c %s "$dir/train.skels")
values=$(( $(head -c 100000000 "$dir/block.skels" | wc -w) * copies ))
frames=$(( values / 151 ))
float_mb=$(( frames * 151 * 4 / 1024 / 1024 ))
echo "train.skels: $((skels_bytes / 1024 / 1024)) MiB, $((64 * copies)) sequences, $frames frames"
echo "floats kept: $float_mb MiB (+ dev and test: $(( 2 * frames / copies * 151 * 4 / 1024 / 1024 )) MiB)"

/usr/bin/time -v "$momp" data "$dir/mem.yaml" > "$dir/momp_data.out" 2> "$dir/time.out" || {
  cat "$dir/momp_data.out" "$dir/time.out" >&2
  exit 1
}
grep -E "^  train " "$dir/momp_data.out"
rss_kb=$(awk -F': ' '/Maximum resident set size/ {print $2}' "$dir/time.out")
wall=$(awk -F': ' '/Elapsed \(wall clock\)/ {print $2}' "$dir/time.out")
echo "peak RSS: $((rss_kb / 1024)) MiB, wall $wall"
awk -v r="$rss_kb" -v f="$float_mb" -v s="$skels_bytes" 'BEGIN {
  printf "peak RSS / floats kept = %.2f, peak RSS / skels text = %.2f\n", r / 1024 / f, r * 1024 / s }'
