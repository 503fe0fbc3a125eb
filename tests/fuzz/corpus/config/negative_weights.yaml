training:
  model_dir: r
  max_steps: 10
  loss_weights: {ctc: -1, regression: .nan}
  stage: {type: bcd, eps_start: 2}
