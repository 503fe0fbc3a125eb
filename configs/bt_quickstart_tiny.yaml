# The tiny quickstart's back-translation evaluator (`bash experiments/quickstart.sh --tiny`, run by
# CI as a ctest): configs/bt_quickstart.yaml on configs/quickstart_tiny.yaml's corpus (600
# training sentences) with fewer steps. configs/quickstart_tiny.yaml finds it through
# testing.bt_model and refuses its results below testing.bt_bleu4_floor.
#   momp train configs/bt_quickstart_tiny.yaml      # into runs/quickstart-tiny/bt
#   momp test configs/bt_quickstart_tiny.yaml       # its ceiling on dev and test
data:
  # The text the evaluator writes: the corpus' sentences (data.src must be text). Required.
  src: text
  # The poses it reads. Default skels (the only choice).
  trg: skels
  # Sequence-id extension. Default files.
  files: files
  # The recognition head's CTC targets. Default gloss.
  gloss: gloss
  # Gloss clean-up on load (docs/data.md). momp synth writes cleaned glosses. Default none.
  gloss_cleanup: none
  # The quickstart's own corpus: configs/quickstart_tiny.yaml's data: paths
  # (experiments/quickstart.sh --tiny renders it there, or under --out).
  train: runs/quickstart-tiny/data/train
  dev: runs/quickstart-tiny/data/dev
  test: runs/quickstart-tiny/data/test
  # Every k-th frame is read. Produced poses at skip_frames s are read at every (k / s)-th frame,
  # so k must be a multiple of the pose config's skip_frames (configs/quickstart_tiny.yaml: 1).
  # 2 halves the encoder's sequences; the 25 fps motion loses nothing a reader needs. Default 1.
  skip_frames: 2
  # Drop training sequences with more tokens or kept frames than this. Default 300.
  max_sent_length: 300

model:
  # The back-translation model: sign_language_transformer (the only translator type).
  type: sign_language_transformer
  # Label smoothing of the translation cross-entropy, [0, 1). SLT's default 0.
  label_smoothing: 0.0
  # CTC gloss recognition on the encoder output: ctc (default when the data has glosses) or none.
  recognition_head: {type: ctc}
  encoder:
    # Every key as in the pose configs (configs/momp_t2p.yaml). SLT: 3 layers, 8 heads, 512, 2048;
    # configs/bt_eval.yaml: 2, 4, 128, 512.
    type: transformer_encoder
    num_layers: 2
    num_heads: 4
    hidden_size: 64
    ff_size: 256
    dropout: 0.1
    embeddings: {embedding_dim: 64, dropout: 0.1}
  decoder:
    type: transformer_decoder
    num_layers: 1
    num_heads: 4
    hidden_size: 64
    ff_size: 256
    dropout: 0.1
    embeddings: {embedding_dim: 64, dropout: 0.1}

training:
  # Every key is documented in docs/training.md. SLT: Adam 1e-3, betas (0.9, 0.998), weight
  # decay 1e-3, batch 32, plateau on dev BLEU-4 (patience 8, factor 0.7), validation every 100.
  stage: {type: joint}
  # Terms: ctc (gloss recognition) and translation (text), SLT's weights 1 and 1.
  loss_weights: {ctc: 1, translation: 1}
  optimizer: adam
  learning_rate: 0.001
  adam_betas: [0.9, 0.998]
  weight_decay: 0.001
  learning_rate_min: 1.0e-6
  clip_grad_norm: 5.0
  scheduling: plateau
  patience: 8
  decrease_factor: 0.7
  max_steps: 500
  batch_size: 32
  random_seed: 42
  validation_freq: 250
  # The first n dev sentences each validation decodes (0: all 64).
  validation_sentences: 0
  # Model selection by dev BLEU-4 (higher is better): the only metric for a translator.
  eval_metric: bleu4
  logging_freq: 100
  diagnose_gradients: false
  # Beside the pose run (runs/quickstart-tiny/run); configs/quickstart_tiny.yaml's testing.bt_model.
  model_dir: runs/quickstart-tiny/bt
  keep_last_ckpts: 2

testing:
  # Text decoding: beam_size 1 is greedy (the tables' default); above 1, SLT's beam search with
  # length penalty ((5 + len) / 6)^alpha (alpha -1: none). Defaults 1 and -1.
  beam_size: 1
  alpha: -1
  # At most this many words per sentence (SLT's hard cap; the grammar's longest is shorter).
  # Default 30.
  max_output_length: 30
  # CTC gloss decoding: 1 is the best path, above 1 prefix beam search. Default 1.
  gloss_beam: 1
  # Sequences per decoding batch. Default 32.
  batch_size: 32
