# MOMP, Text-to-Pose, with per-frame MLP experts in place of the causal transformer experts:
# the momp_t2p model with `pose_head.expert.type: mlp` (each expert maps r_t alone to a frame,
# no temporal context), a research ablation. Everything else is configs/momp_t2p.yaml.
#   momp describe configs/momp_mlp_experts_t2p.yaml
# data: is the rendered synth-phoenix corpus (`momp synth configs/synth_phoenix.yaml`).
#   momp train configs/momp_mlp_experts_t2p.yaml          # into runs/momp_mlp_experts_t2p
#   momp test configs/momp_mlp_experts_t2p.yaml
data:
  # Source side: text (Text-to-Pose) or gloss (Gloss-to-Pose). Default text.
  src: text
  # Target extension, the skeletons (the only choice). Default skels.
  trg: skels
  # Sequence-id extension. Default files.
  files: files
  # Gloss extension: the CTC target of L_T. Default gloss.
  gloss: gloss
  # Gloss clean-up on load: none (the lines as written: PT-format files are clean already and
  # keep repeated neighbours) or phoenix (clean_phoenix_gloss, for raw PHOENIX annotation;
  # docs/data.md). Default none.
  gloss_cleanup: none
  # Split prefixes without extension, relative to the working directory. Required.
  train: data/synth_phoenix/train
  dev: data/synth_phoenix/dev
  test: data/synth_phoenix/test
  # Keep every k-th frame. Default 1 (the MOMP paper does not say; docs/model.md, BCD training).
  # Range: 1..1000.
  skip_frames: 1
  # Drop training sequences with more source tokens or kept frames than this. Default 300.
  # Range: 1..2^20.
  max_sent_length: 300

model:
  # Which model: a preset of the composition (docs/layers.md). Choices: momp,
  # progressive_transformer, pose_model. Required.
  type: momp
  # Gaussian noise on the decoder input during training (docs/model.md, Gaussian noise
  # augmentation). Default false.
  gaussian_noise: true
  # Noise scale in units of last epoch's per-feature error std. Default 5. Range: finite, >= 0.
  noise_rate: 5
  # An auxiliary head on r. ctc: a Linear(d -> gloss vocabulary) carrying the CTC translation
  # loss L_T (needs gloss data); none: no auxiliary head. Default for momp: ctc.
  aux_head:
    type: ctc
  encoder:
    # Encoder stack. Default transformer_encoder.
    type: transformer_encoder
    # Layers. Default 2. Range: 1..256.
    num_layers: 2
    # Heads; must divide hidden_size. Default 4 (the paper: 2). Range: 1..2^20.
    num_heads: 2
    # Width d. Default 512 (the paper: 256). Range: 1..2^20.
    hidden_size: 256
    # Feed-forward width; the paper does not say, 512 lands at 7.72M. Default 2048. Range: 1..2^20.
    ff_size: 512
    # Residual and attention-weight dropout. Default 0.0. Range: [0, 1).
    dropout: 0.0
    # PT's fixed 0.1 feed-forward dropout (docs/model.md, Feed-forward dropout quirk). Default false.
    pt_fixed_ff_dropout: true
    embeddings:
      # Must equal hidden_size. Default hidden_size.
      embedding_dim: 256
      # Dropout after embedding + positional encoding. Default 0.0. Range: [0, 1).
      dropout: 0.0
  decoder:
    # Decoder stack. Default transformer_decoder.
    type: transformer_decoder
    # Layers. Default 2. Range: 1..256.
    num_layers: 2
    # Heads; must divide hidden_size. Default 4 (the paper: 2). Range: 1..2^20.
    num_heads: 2
    # Width; must equal the encoder's. Default 512 (the paper: 256). Range: 1..2^20.
    hidden_size: 256
    # Feed-forward width. Default 2048. Range: 1..2^20.
    ff_size: 512
    # Residual and attention-weight dropout. Default 0.0. Range: [0, 1).
    dropout: 0.0
    # PT's fixed 0.1 feed-forward dropout. Default false.
    pt_fixed_ff_dropout: true
    embeddings:
      # Must equal hidden_size. Default hidden_size.
      embedding_dim: 256
      # Dropout after the frame embedding + positional encoding. Default 0.0. Range: [0, 1).
      dropout: 0.0
  pose_head:
    # What turns r into frames. Choices: linear (PT's output layer), motion_primitives (the
    # mixture of motion primitives), mdn (mixture density network). Default for momp:
    # motion_primitives.
    type: motion_primitives
    # K, the number of motion primitives (Table 1 sweeps 6..10). Default 8. Range: 1..1024.
    num_experts: 8
    # Mixture output at inference: blend (soft, eq. 6), sample, argmax. Default blend.
    mode: blend
    # Use eq. 9/10 exactly as printed (they cancel: L_B + L_V = 0). Default false.
    literal_eq9_eq10: false
    # Parameter group of the gating network (its own learning rate, frozen in F steps).
    # Default gating.
    gating_group: gating
    expert:
      # The K experts: per-frame two-layer MLPs (r_t -> hidden_size, ReLU -> 151), the ablation
      # of the causal transformer experts that asks what their temporal context adds.
      # Choices: causal_transformer (default), mlp.
      type: mlp
      # Hidden width. Default 256. Range: 1..2^20.
      hidden_size: 256
      # Dropout after the ReLU. Default 0.0. Range: [0, 1).
      dropout: 0.0
    gating:
      # The gating network: a mixture network type (same choices), Linear -> K logits,
      # softmax per frame. Default causal_transformer.
      type: causal_transformer
      # Default 128. Range: 1..2^20.
      hidden_size: 128
      # Default 2. Range: 1..256.
      num_layers: 2
      # Default 2. Range: 1..2^20.
      num_heads: 2
      # Default 512. Range: 1..2^20.
      ff_size: 512
      # Default 0.0. Range: [0, 1).
      dropout: 0.0
      # Default false.
      positional_encoding: false

training:
  # Every key is commented in configs/momp_t2p.yaml and docs/training.md.
  stage: {type: bcd, f_per_g: 3, eps_start: 0.5, eps_end: 0.0, gating_group: gating}
  loss_weights: {ctc: 2, regression: 1, balance: 1, variance: 1}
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
  model_dir: runs/momp_mlp_experts_t2p
  keep_last_ckpts: 3

testing:
  # The back-translation evaluator's run directory (`momp train configs/bt_eval.yaml` writes
  # it): `momp test` reads the produced poses back into text with it and prints BLEU-1..4,
  # ROUGE-L and WER beside its reading of the ground truth (docs/evaluation.md). Default: none.
  bt_model: runs/bt_eval
  # `momp test` exits 4 when the evaluator reads the ground-truth dev poses below this BLEU-4.
  # Default 10.
  bt_bleu4_floor: 10
