model:
  type: momp
  encoder: {num_layers: 1, num_heads: 2, hidden_size: 8, ff_size: 8}
  decoder: {num_layers: 1, num_heads: 2, hidden_size: 8, ff_size: 8}
  pose_head: {type: motion_primitives, num_experts: 1000000000000}
