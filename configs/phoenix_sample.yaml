# The five-sequences-per-split PHOENIX14T sample that ships with Progressive Transformers
# (../shared/data/phoenix14t_sample, byte-identical to PT's Data/tmp). Paths are relative to the
# working directory: run from the repository root, e.g.
#   momp data configs/phoenix_sample.yaml
#   momp data configs/phoenix_sample.yaml --compare ../shared/data/phoenix14t_sample/dev
# Only the data: section is here; training configs add model:, training:, testing:.
data:
  # Source side. Choices: text (Text-to-Pose, reads X.text) or gloss (Gloss-to-Pose, reads the
  # gloss file named by `gloss`). Default: text.
  src: text
  # Target extension: the skeleton file, 150 joint values + 1 counter per frame. Choices: skels.
  # Default: skels.
  trg: skels
  # Extension of the sequence-id file (one id per line). Default: files.
  files: files
  # Extension of the gloss file: the CTC target (and the source when src is gloss).
  # Default: gloss.
  gloss: gloss
  # What the loader does to each gloss line. Choices: none (the line as written: PT-format
  # files, like the sample, are clean already and keep repeated neighbours, as PT trains on
  # them) or phoenix (clean_phoenix_gloss, docs/model.md, Gloss clean-up: for raw PHOENIX
  # annotation with __ON__, loc-, -PLUSPLUS, spelled letters). Default: none.
  gloss_cleanup: none
  # Split path prefixes without extension (X.text, X.gloss, X.files, X.skels, optional X.prims).
  # Relative paths resolve against the working directory. Required, no default.
  train: ../shared/data/phoenix14t_sample/train
  dev: ../shared/data/phoenix14t_sample/dev
  test: ../shared/data/phoenix14t_sample/test
  # Keep every k-th frame (frames 0, k, 2k, ...). Integer >= 1. Default: 1. PT's original run
  # used 2; the MOMP paper does not say. Range: 1..1000.
  skip_frames: 1
  # Train only: drop a sequence whose source tokens or (kept) frames exceed this. Integer >= 1.
  # Default: 300 (PT). Dev and test are never filtered. Range: 1..2^20.
  max_sent_length: 300
  # Optional vocabulary files, one token per line, specials first. Default: "" (unset), which
  # builds them from the train split: source <unk> <pad> <s> </s> + tokens, gloss <si> <unk>
  # <pad> + glosses, by frequency then alphabetically.
  # src_vocab: path/to/src_vocab.txt
  # gloss_vocab: path/to/gloss_vocab.txt
