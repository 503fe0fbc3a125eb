# Table 4: Progressive Transformers, gloss to pose (our run).
# configs/pt_g2p.yaml as it is.
# A row of `momp reproduce` (docs/reproduce.md): this file's bytes key its results, and the
# scale's recipe is applied on top. Every key is documented in configs/pt_g2p.yaml.
data:
  src: gloss
  trg: skels
  files: files
  gloss: gloss
  gloss_cleanup: none
  train: data/synth_phoenix/train
  dev: data/synth_phoenix/dev
  test: data/synth_phoenix/test
  skip_frames: 2
  max_sent_length: 300
model:
  type: progressive_transformer
  gaussian_noise: true
  noise_rate: 5
  aux_head: none
  encoder:
    type: transformer_encoder
    num_layers: 2
    num_heads: 4
    hidden_size: 512
    ff_size: 2048
    dropout: 0.0
    pt_fixed_ff_dropout: true
    embeddings:
      embedding_dim: 512
      dropout: 0.0
  decoder:
    type: transformer_decoder
    num_layers: 2
    num_heads: 4
    hidden_size: 512
    ff_size: 2048
    dropout: 0.0
    pt_fixed_ff_dropout: true
    embeddings:
      embedding_dim: 512
      dropout: 0.0
  pose_head:
    type: linear
training:
  stage: {type: joint}
  loss_weights: {regression: 1}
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
  model_dir: runs/tables/pt_g2p
  keep_last_ckpts: 3
