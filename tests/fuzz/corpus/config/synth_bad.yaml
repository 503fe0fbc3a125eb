synth:
  seed: -1
  sizes: {train: 0}
