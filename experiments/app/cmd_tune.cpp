// `momp tune [--out FILE] [--quick] [--seconds S]`: measures GEMM tunings on this device and
// writes its entry into the tuning file (experiments/bench/tune_gemm.hpp, docs/tuning.md).
#include <memory>

#include "core/error.hpp"
#include "experiments/app/command.hpp"
#include "experiments/bench/tune_gemm.hpp"

namespace momp {
namespace {

std::function<int()> setup_tune(CLI::App& sub) {
  auto o = std::make_shared<GemmTuneOptions>();
  sub.add_option("--out", o->out,
                 "tuning file to write or merge into (default: $MOMP_TUNING, else "
                 "$XDG_CONFIG_HOME/momp/tuning.json, else ~/.config/momp/tuning.json)");
  sub.add_flag("--quick", o->quick, "9 shapes, 5 candidates, 2 timed runs each: a check, not a tuning");
  sub.add_option("--seconds", o->seconds,
                 "timed seconds per candidate over its shapes (default 2; --quick 0)")
      ->check(CLI::Range(0.0, 3600.0));
  return [o] { return run_gemm_tune(*o, cli_device_unannounced); };
}

MOMP_REGISTER(Command, "tune",
              Command{72, "Measure GEMM tuning parameters on this device and write its tuning-file entry",
                      setup_tune});

}  // namespace
}  // namespace momp
