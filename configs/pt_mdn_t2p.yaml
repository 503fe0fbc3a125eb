# Progressive Transformer + Mixture Density Network, Text-to-Pose: the pt_t2p model with an MDN
# pose head in place of the linear output layer (the MDN baseline of Tables 4 and 5).
#   momp describe configs/pt_mdn_t2p.yaml
# data: is the rendered synth-phoenix corpus (`momp synth configs/synth_phoenix.yaml`).
#   momp train configs/pt_mdn_t2p.yaml          # into runs/pt_mdn_t2p
#   momp test configs/pt_mdn_t2p.yaml
data:
  # Source side: gloss (Gloss-to-Pose) or text (Text-to-Pose). Default text.
  src: text
  # Target extension, the skeletons (the only choice). Default skels.
  trg: skels
  # Sequence-id extension. Default files.
  files: files
  # Gloss (CTC target) extension; also the source when src is gloss. Default gloss.
  gloss: gloss
  # Gloss clean-up on load: none (the lines as written: PT-format files are clean already and
  # keep repeated neighbours) or phoenix (clean_phoenix_gloss, for raw PHOENIX annotation;
  # docs/data.md). Default none.
  gloss_cleanup: none
  # Split prefixes without extension, relative to the working directory. Required.
  train: data/synth_phoenix/train
  dev: data/synth_phoenix/dev
  test: data/synth_phoenix/test
  # Keep every k-th frame. Default 1; PT's original run used 2. Range: 1..1000.
  skip_frames: 2
  # Drop training sequences with more source tokens or kept frames than this. Default 300.
  # Range: 1..2^20.
  max_sent_length: 300

model:
  # Which model. Choices: progressive_transformer, momp (when it lands). Required.
  type: progressive_transformer
  # Gaussian noise on the decoder input during training (docs/model.md, Gaussian noise
  # augmentation). Default false.
  gaussian_noise: true
  # Noise scale in units of last epoch's per-feature prediction-error std. Default 5.
  # Range: finite, >= 0.
  noise_rate: 5
  # An auxiliary head on r: none (default for progressive_transformer) or ctc.
  aux_head: none
  encoder:
    # Encoder stack type. Default transformer_encoder (the only choice for now).
    type: transformer_encoder
    # Layers. Default 2. Range: 1..256.
    num_layers: 2
    # Attention heads; must divide hidden_size. Default 4. Range: 1..2^20.
    num_heads: 4
    # Model width d. Default 512. Range: 1..2^20.
    hidden_size: 512
    # Feed-forward width. Default 2048. Range: 1..2^20.
    ff_size: 2048
    # Residual and attention-weight dropout. Default 0.0, range [0, 1).
    dropout: 0.0
    # PT never passes the dropout into its feed-forward blocks, so they always run at 0.1;
    # true reproduces that. Default false.
    pt_fixed_ff_dropout: true
    embeddings:
      # Must equal hidden_size (the embedding feeds the stack). Default hidden_size.
      embedding_dim: 512
      # Dropout after embedding + positional encoding. Default 0.0. Range: [0, 1).
      dropout: 0.0
  decoder:
    # Decoder stack type. Default transformer_decoder (the only choice for now).
    type: transformer_decoder
    # Layers. Default 2. Range: 1..256.
    num_layers: 2
    # Attention heads; must divide hidden_size. Default 4. Range: 1..2^20.
    num_heads: 4
    # Model width; must equal the encoder's. Default 512. Range: 1..2^20.
    hidden_size: 512
    # Feed-forward width. Default 2048. Range: 1..2^20.
    ff_size: 2048
    # Residual and attention-weight dropout. Default 0.0. Range: [0, 1).
    dropout: 0.0
    # See encoder.pt_fixed_ff_dropout. Default false.
    pt_fixed_ff_dropout: true
    embeddings:
      # Must equal hidden_size. Default hidden_size.
      embedding_dim: 512
      # Dropout after the frame embedding + positional encoding. Default 0.0. Range: [0, 1).
      dropout: 0.0
  pose_head:
    # A mixture density network (the "Mixture Density Networks" baseline of Tables 4 and 5,
    # Saunders et al. IJCV 2021): per frame N diagonal Gaussians over the 150 joint values,
    # mixing weights by softmax, trained by their negative log-likelihood; the counter by its
    # own Linear and the regression loss. Inference takes the mean of the heaviest component.
    type: mdn
    # N, Gaussian components per frame. Default 5. Range: 1..1024.
    num_components: 5
    # Added to each variance exp(log_var), so none falls below it. Default 1e-4.
    # Range: finite, >= 0.
    var_floor: 1.0e-4

training:
  # Every key is commented in configs/momp_t2p.yaml and docs/training.md.
  # PT trains every parameter every step.
  stage: {type: joint}
  loss_weights: {mdn_nll: 1, regression: 1}
  regression: {kind: mse, mask: lengths, normalisation: frame_mean}
  optimizer: adam
  learning_rate: 0.001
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
  model_dir: runs/pt_mdn_t2p
  keep_last_ckpts: 3

testing:
  # The back-translation evaluator's run directory (`momp train configs/bt_eval.yaml` writes
  # it): `momp test` reads the produced poses back into text with it and prints BLEU-1..4,
  # ROUGE-L and WER beside its reading of the ground truth (docs/evaluation.md). Default: none.
  bt_model: runs/bt_eval
  # `momp test` exits 4 when the evaluator reads the ground-truth dev poses below this BLEU-4.
  # Default 10.
  bt_bleu4_floor: 10
