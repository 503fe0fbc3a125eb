data:
  train: a/train
  dev: a/train
  test: a/test
  skip_frames: 0
