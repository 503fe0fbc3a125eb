// `momp describe CONFIG`: the model's module tree (a pose model's or the back-translation
// evaluator's) with parameter counts per module and in total. Reads the data: section only for the vocabulary
// sizes (train's skeleton values are counted for the length filter, not parsed; nothing when both vocabulary
// files are set) and model:, then the memory estimate (docs/training.md, Memory estimate) beside the
// device's memory.
#include <cstdio>

#include "experiments/data/corpus.hpp"
#include "experiments/app/command.hpp"
#include "experiments/data/run_vocabularies.hpp"
#include "experiments/eval/back_translation.hpp"
#include "layers/model.hpp"

namespace momp {
namespace {

std::function<int()> setup_describe(CLI::App& sub) {
  auto config = std::make_shared<std::string>();
  auto sets = std::make_shared<std::vector<std::string>>();
  sub.add_option("config", *config, "experiment YAML (reads data: and model:)")->required();
  sub.add_option("--set", *sets, "override a key: --set model.encoder.num_layers=3 (value parsed as YAML)");
  return [config, sets] {
    ConfigNode root = ConfigNode::load_file(*config);
    for (const auto& s : *sets) root.apply_override(s);
    DataConfig data = DataConfig::from_config(root);
    RunVocabularies vocabs = load_run_vocabularies(data);
    // The memory estimate's shape: training.batch_size sequences of data.max_sent_length (the
    // longest a training sequence can be; the trainer uses the longest it loaded).
    const size_t batch = root.child("training").get_size("batch_size", 32, 1, 65536);
    const size_t length = (size_t)data.max_sent_length;
    // A back-translation evaluator reads poses and writes the source vocabulary's text.
    const ConfigNode model = root.section("model");
    const bool translator = is_translator(model);
    std::unique_ptr<ParamGroups> groups;
    std::unique_ptr<Layer> tree;
    MemoryEstimate memory;
    if (translator) {
      ModelSizes sizes = translator_sizes(vocabs);
      sizes.batch = batch;
      sizes.length = length;
      BuiltTranslator b = build_translator(model, sizes);
      groups = std::move(b.groups), tree = std::move(b.model), memory = b.memory;
    } else {
      BuiltModel b =
          build_model(model, {vocabs.source.size(), vocabs.gloss.size(), kFrameValues, batch, length});
      groups = std::move(b.groups), tree = std::move(b.model), memory = b.memory;
    }
    std::printf("config: %s\nvocabularies: %s %zu, gloss %zu (%s)\n\n", config->c_str(),
                translator ? "text (written)" : "source", vocabs.source.size(), vocabs.gloss.size(),
                vocabs.origin.c_str());
    std::printf("%-48s %12s  %s\n", "module (type)", "parameters", "options");
    std::printf("%s", describe_tree(*tree).c_str());
    std::printf("parameter groups:");
    for (const auto& g : groups->all())
      std::printf(" %s %zu%s", g->name().c_str(), g->count(), g->trainable() ? "" : " (buffers)");
    std::printf("\n");
    const DeviceInfo& info = cli_device()->info();
    const bool fits = memory.total() <= (double)info.global_mem_bytes;
    std::printf("device memory: about %s; the device has %s (%s)\n", memory.describe().c_str(),
                format_bytes((double)info.global_mem_bytes).c_str(),
                fits ? "fits" : "does not fit: train and test refuse it");
    return 0;
  };
}

MOMP_REGISTER(Command, "describe",
              Command{20, "Print the model's module tree and parameter counts", setup_describe});

}  // namespace
}  // namespace momp
