# Table 2: - L_B (no expert-balance loss).
# configs/momp_g2p.yaml with lambda_B 0.
# A row of `momp reproduce` (docs/reproduce.md): this file's bytes key its results, and the
# scale's recipe is applied on top. Every key is documented in configs/momp_g2p.yaml.
data:
  src: gloss
  trg: skels
  files: files
  gloss: gloss
  gloss_cleanup: none
  train: data/synth_phoenix/train
  dev: data/synth_phoenix/dev
  test: data/synth_phoenix/test
  skip_frames: 1
  max_sent_length: 300
model:
  type: momp
  gaussian_noise: true
  noise_rate: 5
  aux_head: none
  encoder:
    type: transformer_encoder
    num_layers: 2
    num_heads: 2
    hidden_size: 256
    ff_size: 512
    dropout: 0.0
    pt_fixed_ff_dropout: true
    embeddings:
      embedding_dim: 256
      dropout: 0.0
  decoder:
    type: transformer_decoder
    num_layers: 2
    num_heads: 2
    hidden_size: 256
    ff_size: 512
    dropout: 0.0
    pt_fixed_ff_dropout: true
    embeddings:
      embedding_dim: 256
      dropout: 0.0
  pose_head:
    type: motion_primitives
    num_experts: 8
    mode: blend
    literal_eq9_eq10: false
    gating_group: gating
    expert:
      type: causal_transformer
      hidden_size: 128
      num_layers: 2
      num_heads: 2
      ff_size: 512
      dropout: 0.0
      positional_encoding: false
    gating:
      type: causal_transformer
      hidden_size: 128
      num_layers: 2
      num_heads: 2
      ff_size: 512
      dropout: 0.0
      positional_encoding: false
training:
  stage: {type: bcd, f_per_g: 3, eps_start: 0.5, eps_end: 0.0, gating_group: gating}
  loss_weights: {regression: 1, balance: 0, variance: 1}
  regression: {kind: mse, mask: lengths, normalisation: frame_mean}
  optimizer: adam
  learning_rate: 0.001
  group_learning_rates: {gating: 0.0001}
  stop_group: main
  learning_rate_min: 0.0002
  clip_grad_norm: 5.0
  scheduling: plateau
  patience: 7
  decrease_factor: 0.7
  max_steps: 40000
  batch_size: 32
  random_seed: 27
  validation_freq: 1000
  validation_sentences: 32
  eval_metric: dtw
  logging_freq: 100
  model_dir: runs/tables/momp_g2p_no_lb
  keep_last_ckpts: 3
