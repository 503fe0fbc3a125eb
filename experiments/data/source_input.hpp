// A source sentence typed by a user, put in the form of the corpus files it will be looked up
// against (docs/model.md, Corpus files): `momp produce` reads its --text / --gloss through this.
// The loader reads corpus lines as written, because the PT files are in this form already.
#pragma once
#include <string>
#include <vector>

#include "experiments/data/pt_loader.hpp"

namespace momp {

/// The line in the corpus form of data.src `src`:
///  - "text": lowercased (ASCII and the German capitals Ä Ö Ü, in UTF-8); . ! ? become the
///    token "." and , ; : " ( ) are dropped (PHOENIX14T's .text lines hold no punctuation but a
///    final " ."); tokens joined by single spaces; a final " ." added when missing;
///  - "gloss": cleaned by clean_phoenix_gloss when `cleanup` is phoenix (as the loader cleans raw
///    annotation), then uppercased (ASCII and ä ö ü), tokens joined by single spaces.
/// An Error for another src or a line with no token.
std::string normalise_source_input(const std::string& line, const std::string& src, GlossCleanup cleanup);

}  // namespace momp
