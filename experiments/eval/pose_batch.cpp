#include "experiments/eval/pose_batch.hpp"

#include <algorithm>

#include "experiments/data/batching.hpp"
#include "experiments/data/pt_loader.hpp"

namespace momp {

EncodedSplit encode_split(const Split& split, const RunVocabularies& vocabs, const std::string& src_kind) {
  EncodedSplit enc;
  enc.split = &split;
  enc.src_pad = vocabs.source.pad();
  enc.gloss_pad = vocabs.gloss.pad();
  const bool glosses = vocabs.gloss.size() > vocabs.gloss.specials();
  for (const Sequence& q : split.sequences) {
    enc.src.push_back(vocabs.source.encode(source_line(q, src_kind)));
    if (glosses) enc.gloss.push_back(vocabs.gloss.encode(q.gloss));
  }
  return enc;
}

DeviceBatch upload_batch(Device& d, const EncodedSplit& enc, const std::vector<size_t>& indices) {
  MOMP_CHECK(enc.split && !indices.empty(), "upload_batch: empty batch");
  const Split& split = *enc.split;
  DeviceBatch out;
  out.indices = indices;
  std::vector<const Sequence*> seqs;
  std::vector<std::vector<int32_t>> src, gloss;
  for (size_t i : indices) {
    MOMP_CHECK(i < split.sequences.size(), "upload_batch: index " << i << " is outside the split");
    const Sequence& q = split.sequences[i];
    if (q.frames < 2)
      throw DataError(split.prefix + ": sequence " + q.id + " has " + std::to_string(q.frames) +
                      " frame(s); a training pair needs at least 2");
    seqs.push_back(&q);
    src.push_back(enc.src[i]);
    if (!enc.gloss.empty()) gloss.push_back(enc.gloss[i]);
  }
  const PaddedFrames frames = pad_frames(seqs);
  const PaddedTokens tokens = pad_tokens(src, enc.src_pad);
  const size_t B = seqs.size(), T = frames.max_frames - 1, F = kFrameValues;
  // Input t is frame t, target t is frame t + 1: two copies of the padded frames, shifted.
  std::vector<float> in(B * T * F, 0.0f), target(B * T * F, 0.0f);
  std::vector<int32_t> trg_lengths(B);
  for (size_t b = 0; b < B; ++b) {
    std::copy(frames.frame(b, 0), frames.frame(b, 0) + T * F, in.begin() + (std::ptrdiff_t)(b * T * F));
    std::copy(frames.frame(b, 1), frames.frame(b, 1) + T * F, target.begin() + (std::ptrdiff_t)(b * T * F));
    trg_lengths[b] = frames.lengths[b] - 1;
    out.frames += (size_t)trg_lengths[b];
  }
  out.model.src = Tensor::from_host_i32(d, {B, tokens.max_tokens}, tokens.ids);
  out.model.src_lengths = Tensor::from_host_i32(d, {B}, tokens.lengths);
  out.model.trg_input = Tensor::from_host(d, {B, T, F}, in);
  out.model.trg_lengths = Tensor::from_host_i32(d, {B}, trg_lengths);
  out.targets.frames = Tensor::from_host(d, {B, T, F}, target);
  out.targets.lengths = out.model.trg_lengths;
  if (!gloss.empty()) {
    const PaddedTokens g = pad_tokens(gloss, enc.gloss_pad);
    out.targets.gloss = Tensor::from_host_i32(d, {B, g.max_tokens}, g.ids);
    out.targets.gloss_lengths = Tensor::from_host_i32(d, {B}, g.lengths);
  }
  return out;
}

std::vector<size_t> index_range(size_t first, size_t n, size_t size) {
  std::vector<size_t> out;
  for (size_t i = first; i < std::min(size, first + n); ++i) out.push_back(i);
  return out;
}

}  // namespace momp
