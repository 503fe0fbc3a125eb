# synth-phoenix: the real PHOENIX14T sentences and glosses (7096/519/642), rendered by the
# synthetic signer with a shared inventory of motion primitives; X.prims records which
# primitive made every frame (docs/synth.md).
#   momp synth configs/synth_phoenix.yaml         # writes the data: prefixes below
#   momp data configs/synth_phoenix.yaml --compare ../shared/data/phoenix14t_sample/train
# `momp synth ... --out DIR` writes DIR/{train,dev,test}.* instead, plus DIR/config.yaml whose
# data: prefixes point there.

synth:
  # Which corpus to render. Default synth-quickstart.
  # Choices: synth-quickstart (weather grammar), synth-phoenix (PHOENIX14T sentences, needs
  # source), synth-phoenix-unique (PHOENIX14T sentences, a private motion per gloss).
  corpus: synth-phoenix
  # Seed of everything random: grammar, primitive inventory, lexicon, signers, timing, noise.
  # Same seed, same bytes. Default 1. `momp synth --seed N` overrides it.
  seed: 1
  # Number of primitives in the shared inventory (glosses map to 1..max_parts of them).
  # Default 24, choices 1..1000.
  primitives: 24
  # Primitives per gloss: each gloss has 1 or up to max_parts. Default 2, choices 1, 2.
  max_parts: 2
  # Number of synthetic signers (scale, speed, offsets, posture); each sentence gets one.
  # Default 9 (as PHOENIX14T), choices >= 1.
  signers: 9
  # Per-frame jitter scale; 1 reproduces the jitter measured in the PHOENIX14T sample, 0 gives
  # clean motion. Default 1.0, choices [0, 10].
  noise: 1.0
  # Frames per second of the rendered motion. Default 25 (PHOENIX14T), choices [1, 240].
  fps: 25
  # Directory with the PHOENIX14T sentences: {train,dev,test}.text and .gloss, line-parallel,
  # glosses in the raw annotation (cleaned here: docs/model.md, Gloss clean-up). Relative to
  # the working directory. Default ../shared/data/phoenix14t.
  source: ../shared/data/phoenix14t
  # Render only the first N sentences of each split (quick runs); 0 = all. Default 0.
  limit: 0
  # Render threads; 0 = all hardware threads. The output bytes never depend on it. Default 0.
  threads: 0

data:
  # Source side: text (Text2Pose) or gloss (Gloss2Pose). Default text.
  src: text
  # Target file extension: the skeletons. Default skels (the only choice).
  trg: skels
  # Sequence-id file extension. Default files.
  files: files
  # Gloss file extension (the CTC target). Default gloss.
  gloss: gloss
  # Gloss clean-up on load: none (the lines as written) or phoenix (clean_phoenix_gloss, for raw
  # PHOENIX annotation; docs/data.md). momp synth writes cleaned glosses, so both read the same
  # lines. Default none.
  gloss_cleanup: none
  # Split prefixes without extension, relative to the working directory; momp synth writes
  # <prefix>.{text,gloss,skels,files,prims}. Required.
  train: data/synth_phoenix/train
  dev: data/synth_phoenix/dev
  test: data/synth_phoenix/test
  # Keep every k-th frame when loading (labels in .prims are subsampled the same way).
  # Default 1; PT's original run used 2.
  skip_frames: 1
  # Training sequences with more source tokens or frames than this are dropped. Default 300.
  max_sent_length: 300
