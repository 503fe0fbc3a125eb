# MOMP, Text-to-Pose: the paper's stated hyperparameters (docs/model.md, MOMP parameter count) in the configuration that
# lands at 7.72M parameters: translation 2+2 layers, 2 heads, d 256, ff 512; a CTC aux head on r;
# 8 experts and a gating network, each input Linear 256 -> 128 and a 2-layer causal encoder
# (d 128, 2 heads, ff 512).
#   momp describe configs/momp_t2p.yaml
# data: is the rendered synth-phoenix corpus (`momp synth configs/synth_phoenix.yaml`).
#   momp train configs/momp_t2p.yaml          # into runs/momp_t2p (training.model_dir)
#   momp test configs/momp_t2p.yaml           # DTW-MJE of runs/momp_t2p/best.ckpt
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
      # The K experts: a mixture network type. causal_transformer (default): input Linear
      # 256 -> hidden_size, a causal encoder, Linear -> 151; mlp: a per-frame two-layer MLP.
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
      # Add a positional encoding (r already carries position). Default false.
      positional_encoding: false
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
  # The optimizer stage (docs/training.md, Stages): joint (every group, every step), bcd (the
  # paper's block coordinate descent), em (bcd's cycle with F steps on the soft blend).
  stage:
    type: bcd
    # F steps per G step. Default 3 (the paper's best). Range: 1..1000.
    f_per_g: 3
    # Chance of a uniformly random expert in F steps, annealed linearly from eps_start to
    # eps_end over eps_steps steps (default half of max_steps). Defaults 0.5, 0.0.
    # Range: both in [0, 1].
    eps_start: 0.5
    eps_end: 0.0
    # The group that G steps train and F steps freeze. Default gating.
    gating_group: gating
  # Weight of each loss term by name; terms not listed weigh 1 (docs/layers.md, Loss terms).
  # The paper's best T2P: lambda_T (ctc) 2, lambda_A (regression) 1; balance, variance 1.
  # Range: each finite, >= 0.
  loss_weights: {ctc: 2, regression: 1, balance: 1, variance: 1}
  # The regression terms: kind mse | l1; mask lengths | nonzero (PT's target != 0);
  # normalisation frame_mean (squared error summed over a frame, mean over valid frames; the
  # default, docs/training.md, Loss scales), valid_mean, pt (PT's SSE / (B T 151) / B), sum.
  regression: {kind: mse, mask: lengths, normalisation: frame_mean}
  # adam | adamw. Default adam.
  optimizer: adam
  # Learning rate of every group not in group_learning_rates. Default 0.001. Range: finite, > 0.
  learning_rate: 0.001
  # Per named parameter group; the paper: 1e-4 for the gating network. Range: finite, > 0 each.
  group_learning_rates: {gating: 0.0001}
  # Training stops once stop_group's rate falls below this. Default 0.0002 (PT).
  # Range: finite, >= 0.
  learning_rate_min: 0.0002
  # The group the stop rule reads (not gating, whose 1e-4 is already below the minimum).
  # Default main.
  stop_group: main
  # Adam's betas, eps and (coupled, PyTorch Adam) weight decay. Defaults [0.9, 0.999], 1e-8, 0.
  # Range: betas in [0, 1), eps > 0, weight decay >= 0.
  adam_betas: [0.9, 0.999]
  adam_eps: 1.0e-8
  weight_decay: 0.0
  # Gradient-norm clipping over the groups updated in a step; 0 disables. Default 5.0 (PT).
  # Range: finite, >= 0.
  clip_grad_norm: 5.0
  # plateau (PT's ReduceLROnPlateau on the validation DTW) or none. Default plateau.
  scheduling: plateau
  # Validations without improvement before the rates are multiplied by decrease_factor.
  # Defaults 7, 0.7 (PT). Range: patience 0..10^6, decrease_factor in (0, 1).
  patience: 7
  decrease_factor: 0.7
  # Steps to train (a step is one batch; bcd: F and G steps alike). Required. Range: 1..10^12.
  max_steps: 40000
  # Sentences per batch (the paper does not say). Default 32. Range: 1..65536.
  batch_size: 32
  # Reshuffle the length-sorted pools every epoch. Default true.
  shuffle: true
  # Seed of initialisation, batch order, dropout, noise and expert sampling. Default 27 (PT).
  # Range: 0..2^63-1.
  random_seed: 27
  # Steps between validations; each saves a checkpoint. Default 1000. Range: 1..10^12.
  validation_freq: 1000
  # Dev sequences decoded per validation (the first n; 0: all). Default 32. Range: 0..2^20.
  validation_sentences: 32
  # Model selection and the plateau schedule read this (lower is better). Choices: dtw.
  eval_metric: dtw
  # Steps between progress lines (and loss reads from the device). Default 100. Range: 1..10^12.
  logging_freq: 100
  # Per-term gradient norms per module at every validation (costs one forward and backward
  # per term). Default true.
  diagnose_gradients: true
  # The run directory. Required.
  model_dir: runs/momp_t2p
  # Numbered checkpoints kept besides best. Default 3. Range: 1..1000.
  keep_last_ckpts: 3
  # Empty an existing run directory instead of refusing it (--overwrite). Default false.
  overwrite: false

testing:
  # The back-translation evaluator's run directory (`momp train configs/bt_eval.yaml` writes
  # it): `momp test` reads the produced poses back into text with it and prints BLEU-1..4,
  # ROUGE-L and WER beside its reading of the ground truth (docs/evaluation.md). Default: none.
  bt_model: runs/bt_eval
  # `momp test` exits 4 when the evaluator reads the ground-truth dev poses below this BLEU-4.
  # Default 10.
  bt_bleu4_floor: 10
