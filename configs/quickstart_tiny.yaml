# The quickstart's tiny variant (`bash experiments/quickstart.sh --tiny`, run by CI as a ctest):
# configs/quickstart.yaml with 600 training sentences, half the widths, batch 16 and 2400
# steps (README, Quickstart, for the measured times), and the same checks (dev DTW at most 0.8x
# the mean-pose baseline's, gt timing; the dev ceiling of its evaluator,
# configs/bt_quickstart_tiny.yaml, at least testing.bt_bleu4_floor). The keys are commented in
# configs/momp_t2p.yaml.

synth:
  corpus: synth-quickstart
  seed: 1
  sizes: {train: 600, dev: 64, test: 64}

data:
  src: text
  train: runs/quickstart-tiny/data/train
  dev: runs/quickstart-tiny/data/dev
  test: runs/quickstart-tiny/data/test

model:
  type: momp
  gaussian_noise: true
  noise_rate: 5
  aux_head: {type: ctc}
  encoder: {num_layers: 2, num_heads: 4, hidden_size: 64, ff_size: 128, pt_fixed_ff_dropout: true}
  decoder: {num_layers: 2, num_heads: 4, hidden_size: 64, ff_size: 128, pt_fixed_ff_dropout: true}
  pose_head:
    type: motion_primitives
    num_experts: 4
    expert: {type: causal_transformer, hidden_size: 32, num_layers: 1, num_heads: 2, ff_size: 64}
    gating: {type: causal_transformer, hidden_size: 32, num_layers: 1, num_heads: 2, ff_size: 64}

training:
  stage: {type: bcd, f_per_g: 3, eps_start: 0.5, eps_end: 0.0}
  loss_weights: {ctc: 2, regression: 1, balance: 1, variance: 1}
  learning_rate: 0.002
  group_learning_rates: {gating: 0.0001}
  max_steps: 2400
  batch_size: 16
  validation_freq: 1200
  validation_sentences: 32
  logging_freq: 200
  diagnose_gradients: false
  model_dir: runs/quickstart-tiny/run

testing:
  # The back-translation evaluator (configs/bt_quickstart_tiny.yaml's run directory; with
  # --out experiments/quickstart.sh sets this key to <out>/bt) and the BLEU-4 its dev ceiling
  # must reach, else momp test exits 4 (keys as in configs/quickstart.yaml). Measured here: a
  # dev ceiling of BLEU-4 73.65 (500 steps, 64 dev sentences), so the floor is 50.
  bt_model: runs/quickstart-tiny/bt
  bt_bleu4_floor: 50
