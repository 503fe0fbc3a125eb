model:
  type: progressive_transformer
  encoder: {num_layers: 10000, num_heads: 2, hidden_size: 8, ff_size: 8}
  decoder: {num_layers: 1, num_heads: 2, hidden_size: 8, ff_size: 8}
