// PHOENIX gloss clean-up (docs/model.md, Gloss clean-up): turns the raw PHOENIX annotation
// (`__ON__`, `loc-NORD`, `REGEN-PLUSPLUS`, spelled letters, ...) into the cleaned form PT and SLT
// train on. Applied where raw annotation is read: the synth-phoenix renderer's source files
// (synth/synth_corpus.cpp) and, with data.gloss_cleanup: phoenix, the PT loader. PT-format
// files are already clean and are loaded as written by default (cleaning would collapse the
// repeated neighbours they keep).
#pragma once
#include <string>

namespace momp {

/// Cleans one gloss line by the five rules of SLT's clean_phoenix_2014_trans, in order:
/// 1. drop `__LEFTHAND__`, `__EPENTHESIS__`, `__EMOTION__` substrings, then whole `__...__` tokens;
/// 2. strip `loc-`/`cl-` at the token start or after a hyphen, a trailing `-PLUSPLUS`, and the
///    `RAUM` ending of an upper-case token (`NORDRAUM` -> `NORD`; `RAUM` alone is kept);
/// 3. `WIE AUSSEHEN` -> `WIE-AUSSEHEN`;
/// 4. join spelled letters with `+` (`G U NN E R` -> `G+U+NN+E+R`, `SCH U` -> `SCH+U`);
/// 5. collapse consecutive identical tokens.
/// Tokens are split on any whitespace and joined with single spaces.
std::string clean_phoenix_gloss(const std::string& line);

}  // namespace momp
