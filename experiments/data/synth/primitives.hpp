// Motion primitives of the synthetic signer: which hands move, where in signing space they
// start, the path they trace (hold, line, arc, circle, zig-zag, repeated tap), the handshape
// and the duration. The default inventory is shared by all glosses (as cheremes are); the
// "unique" corpus draws one private primitive per gloss part instead.
#pragma once
#include <array>
#include <cstdint>
#include <string>
#include <vector>

#include "experiments/data/synth/rng.hpp"
#include "experiments/data/synth/skeleton.hpp"

namespace momp::synth {

enum class Hands { kDominant, kNonDominant, kBothMirrored, kBothParallel };
enum class PathType { kHold, kLine, kArc, kCircle, kZigzag, kTap };
constexpr int kPathTypes = 6;

const char* hands_name(Hands h);
const char* path_name(PathType p);

/// Named start locations in the dominant arm's canonical frame (x lateral).
struct Location {
  const char* name;
  Vec3 wrist;  ///< wrist target, stored units
};
const std::vector<Location>& locations();

using HandShape = std::array<double, kHandShapeDims>;
/// The handshapes primitives use: B (flat), 5 (open), S (fist), 1 (index), V, claw, C, Y.
const std::vector<std::pair<const char*, HandShape>>& handshapes();
/// The relaxed hand of the rest pose and of a passive non-dominant hand.
const HandShape& relaxed_handshape();

/// Where the hands are between sentences and where an unused hand waits (canonical frame).
constexpr Vec3 kRestWrist{0.19, 0.31, 0.22};
constexpr Vec3 kPassiveWrist{0.17, 0.20, 0.14};

struct Primitive {
  int id = 0;  ///< the label written to X.prims
  Hands hands = Hands::kDominant;
  int location = -1;  ///< index into locations(), -1 when drawn freely (unique corpus)
  Vec3 start;         ///< wrist start, dominant arm's canonical frame
  PathType path = PathType::kHold;
  Vec3 dir{1, 0, 0}, dir2{0, 1, 0};  ///< path direction and the path plane's second axis
  double amplitude = 0.08;           ///< path size, stored units
  int repeats = 1;                   ///< taps, zig-zag periods
  int handshape = -1;                ///< index into handshapes(), -1 when drawn freely
  HandShape shape{};
  double flex = 0, pronation = 0, deviation = 0;  ///< wrist orientation (radians)
  double duration = 0.3;                          ///< seconds at speed 1
};

/// Wrist offset from the start at path time s in [0, 1] (canonical frame, before any
/// mirroring). Zero at s = 0 for every path.
Vec3 path_offset(const Primitive& p, double s);

/// The shared inventory of `count` primitives, deterministic in `seed`. The first 24 hold
/// every path once as dominant, both-mirrored and both-parallel, then dominant and
/// non-dominant in turn; locations and handshapes are spread by permutations.
std::vector<Primitive> make_inventory(int count, uint64_t seed);

/// A primitive drawn freely from `rng` (continuous location, path, handshape, orientation),
/// used once, by one gloss, in the unique control corpus.
Primitive make_free_primitive(int id, Rng& rng);

/// One line per primitive, for docs and `momp synth --list-primitives`.
std::string describe(const Primitive& p);

}  // namespace momp::synth
