data:
  src: text
  trg: skels
  files: files
  gloss: gloss
  gloss_cleanup: none
  train: /work/main/runs/reproduce/small/corpora/synth-phoenix-unique-cc51296a9030-v1/train
  dev: /work/main/runs/reproduce/small/corpora/synth-phoenix-unique-cc51296a9030-v1/dev
  test: /work/main/runs/reproduce/small/corpora/synth-phoenix-unique-cc51296a9030-v1/test
  skip_frames: 2
  max_sent_length: 300
model:
  type: sign_language_transformer
  label_smoothing: 0.0
  recognition_head: {type: ctc}
  encoder:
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
  stage: {type: joint}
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
  validation_sentences: 0
  eval_metric: bleu4
  logging_freq: 500
  diagnose_gradients: false
  model_dir: runs/reproduce/small/synth-phoenix-unique/bt_eval-4b38f25703bc-v1
  keep_last_ckpts: 2
testing:
  beam_size: 1
  alpha: -1
  max_output_length: 30
  gloss_beam: 1
  batch_size: 32
