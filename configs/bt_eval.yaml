# The back-translation evaluator (docs/evaluation.md): Sign Language Transformers (Camgoz et al.
# CVPR 2020) on skeletons, trained once per corpus on the ground-truth poses and then used
# frozen to read produced poses back into text (BLEU-1..4, ROUGE-L) and glosses (WER). Pose
# configs find it through `testing.bt_model`.
#   momp train configs/bt_eval.yaml          # into runs/bt_eval (about 25 minutes on 2 cores)
#   momp test configs/momp_t2p.yaml          # scores MOMP's poses with it
# Sized down from SLT's sign.yaml (3 layers, d 512, ff 2048) so it trains on synth-phoenix in
# under 30 minutes on a 2-core CPU.
data:
  # The text the evaluator writes: the corpus' sentences (data.src must be text). Required.
  src: text
  # The poses it reads. Default skels (the only choice).
  trg: skels
  # Sequence-id extension. Default files.
  files: files
  # The recognition head's CTC targets. Default gloss.
  gloss: gloss
  # Gloss clean-up on load (docs/data.md). Default none.
  gloss_cleanup: none
  # The rendered synth-phoenix corpus (`momp synth configs/synth_phoenix.yaml` writes it).
  train: data/synth_phoenix/train
  dev: data/synth_phoenix/dev
  test: data/synth_phoenix/test
  # Every k-th frame is read. Produced poses at skip_frames s are read at every (k / s)-th frame,
  # so k must be a multiple of each pose config's skip_frames (2 serves 1 and 2). Default 1.
  # Range: 1..1000.
  skip_frames: 2
  # Drop training sequences with more tokens or kept frames than this. Default 300. Range: 1..2^20.
  max_sent_length: 300

model:
  # The back-translation model: sign_language_transformer (the only translator type).
  type: sign_language_transformer
  # Label smoothing of the translation cross-entropy, [0, 1). SLT's default 0.
  label_smoothing: 0.0
  # CTC gloss recognition on the encoder output: ctc (default when the data has glosses) or none.
  recognition_head: {type: ctc}
  encoder:
    # Every key as in the pose configs (configs/momp_t2p.yaml). SLT: 3 layers, 8 heads, 512, 2048.
    type: transformer_encoder
    num_layers: 2
    num_heads: 4
    hidden_size: 128
    ff_size: 512
    dropout: 0.1
    embeddings: {embedding_dim: 128, dropout: 0.1}
  decoder:
    type: transformer_decoder
    num_layers: 2
    num_heads: 4
    hidden_size: 128
    ff_size: 512
    dropout: 0.1
    embeddings: {embedding_dim: 128, dropout: 0.1}

training:
  # Every key is documented in docs/training.md. SLT: Adam 1e-3, betas (0.9, 0.998), weight
  # decay 1e-3, batch 32, plateau on dev BLEU-4 (patience 8, factor 0.7), validation every 100.
  stage: {type: joint}
  # Terms: ctc (gloss recognition) and translation (text), SLT's weights 1 and 1.
  # Range: each finite, >= 0.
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
  max_steps: 4000
  batch_size: 32
  random_seed: 42
  validation_freq: 1000
  # The first n dev sentences each validation decodes (0: all 519). Range: 0..2^20.
  validation_sentences: 0
  # Model selection by dev BLEU-4 (higher is better): the only metric for a translator.
  eval_metric: bleu4
  logging_freq: 100
  diagnose_gradients: false
  model_dir: runs/bt_eval
  keep_last_ckpts: 2

testing:
  # Text decoding: beam_size 1 is greedy (the tables' default); above 1, SLT's beam search with
  # length penalty ((5 + len) / 6)^alpha (alpha -1: none). Defaults 1 and -1. Ranges: beam_size
  # 1..64, alpha [-1, 10].
  beam_size: 1
  alpha: -1
  # At most this many words per sentence (SLT's hard cap). Default 30. Range: 1..400.
  max_output_length: 30
  # CTC gloss decoding: 1 is the best path, above 1 prefix beam search. Default 1. Range: 1..64.
  gloss_beam: 1
  # Sequences per decoding batch. Default 32. Range: 1..4096.
  batch_size: 32
