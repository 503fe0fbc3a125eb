# The synth-phoenix-unique corpus of `momp reproduce` (docs/reproduce.md): the synth: section of
# configs/synth_phoenix_unique.yaml, where every key is documented. The scale's recipe picks how many
# sentences of each split are rendered; this file's bytes key the results made on it.
synth:
  corpus: synth-phoenix-unique
  seed: 1
  primitives: 24
  max_parts: 2
  signers: 9
  noise: 1.0
  fps: 25
  source: ../shared/data/phoenix14t
  limit: 0
  threads: 0
