// The Markdown tables `momp reproduce` writes from results/ (docs/reproduce.md): per table our
// numbers (mean +- sd over seeds) with the paper's beneath them, the evaluator's ceiling,
// DTW-MJE, the expert columns, a sentence on the paper's claim, and a signature line (scale,
// recipe, commits, devices, seeds, config hashes). Nothing in a table depends on wall time, so
// two sittings that train the same runs on the same device write the same bytes.
#pragma once
#include <string>
#include <utility>
#include <vector>

#include "experiments/reproduce/runner.hpp"

namespace momp::reproduce {

/// The Markdown of `id` (table1..table5, deactivation) from the results `reproducer` finds;
/// runs without a result show as "not run" and the claim is left unjudged.
std::string table_markdown(const Reproducer& reproducer, const std::string& id);

/// `readme` with the text between the markers of `scale` replaced by `tables`:
///   <!-- momp reproduce SCALE: begin --> ... <!-- momp reproduce SCALE: end -->
/// An Error when the markers are missing or out of order.
std::string splice_readme(const std::string& readme, const std::string& scale, const std::string& tables);

/// The (config stem, hash prefix) pairs of every signature line in `markdown`
/// ("configs: momp_g2p=0123456789ab, ..."), in order.
std::vector<std::pair<std::string, std::string>> signature_hashes(const std::string& markdown);

}  // namespace momp::reproduce
