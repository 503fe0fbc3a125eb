model:
  type: progressive_transformer
  encoder: {num_layers: 1, num_heads: 1, hidden_size: 4294967296, ff_size: 8}
  decoder: {num_layers: 1, num_heads: 1, hidden_size: 4294967296, ff_size: 8}
