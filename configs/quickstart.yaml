# The quickstart (README, experiments/quickstart.sh): a small MOMP text-to-pose model trained
# with the paper's BCD schedule on synth-quickstart, the corpus momp renders from its built-in
# weather grammar. On 2 cores it trains in a few minutes and must end at most 0.8x the
# mean-pose baseline's dev DTW (gt timing); its produced poses are read back into text by the
# quickstart's evaluator (configs/bt_quickstart.yaml; testing: below).
#   momp synth configs/quickstart.yaml --out runs/quickstart/data   # or: the script does it all
#   momp train configs/bt_quickstart.yaml                           # the evaluator
#   momp train configs/quickstart.yaml
#   momp test configs/quickstart.yaml --require-ratio 0.8
# The keys are those of configs/momp_t2p.yaml (commented there); sizes are smaller here.

synth:
  corpus: synth-quickstart
  seed: 1
  sizes: {train: 2000, dev: 200, test: 200}

data:
  src: text
  train: runs/quickstart/data/train
  dev: runs/quickstart/data/dev
  test: runs/quickstart/data/test

model:
  type: momp
  gaussian_noise: true
  noise_rate: 5
  aux_head: {type: ctc}
  encoder: {num_layers: 2, num_heads: 4, hidden_size: 128, ff_size: 256, pt_fixed_ff_dropout: true}
  decoder: {num_layers: 2, num_heads: 4, hidden_size: 128, ff_size: 256, pt_fixed_ff_dropout: true}
  pose_head:
    type: motion_primitives
    num_experts: 4
    expert: {type: causal_transformer, hidden_size: 64, num_layers: 1, num_heads: 2, ff_size: 128}
    gating: {type: causal_transformer, hidden_size: 64, num_layers: 1, num_heads: 2, ff_size: 128}

training:
  stage: {type: bcd, f_per_g: 3, eps_start: 0.5, eps_end: 0.0}
  loss_weights: {ctc: 2, regression: 1, balance: 1, variance: 1}
  group_learning_rates: {gating: 0.0001}
  max_steps: 2000
  batch_size: 32
  validation_freq: 500
  validation_sentences: 64
  logging_freq: 100
  model_dir: runs/quickstart/run

testing:
  # The back-translation evaluator that reads the produced poses back into text: the run
  # directory of configs/bt_quickstart.yaml (experiments/quickstart.sh trains it first; with
  # --out it sets this key to <out>/bt). momp test prints BLEU-1..4, ROUGE-L and WER of the
  # produced poses beside the evaluator's score on the ground-truth poses (the ceiling).
  bt_model: runs/quickstart/bt
  # momp test exits 4 when the evaluator's dev ceiling is below this BLEU-4 (default 10), and the
  # quickstart fails. Measured here: configs/bt_quickstart.yaml reads the dev poses at BLEU-4
  # 96.48 (README, Quickstart), so 80 leaves a wide margin and still catches a broken evaluator.
  bt_bleu4_floor: 80
