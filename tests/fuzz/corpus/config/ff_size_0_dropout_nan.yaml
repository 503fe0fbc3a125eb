model:
  type: progressive_transformer
  encoder: {num_layers: 1, num_heads: 2, hidden_size: 8, ff_size: 0, dropout: .nan}
  decoder: {num_layers: 1, num_heads: 2, hidden_size: 8, ff_size: 8}
  noise_rate: .inf
