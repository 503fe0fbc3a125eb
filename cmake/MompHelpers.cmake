# Compile settings every momp target shares: C++17, warnings, optional sanitizers.
function(momp_target_defaults target)
  target_compile_features(${target} PUBLIC cxx_std_17)
  set_target_properties(${target} PROPERTIES CXX_EXTENSIONS OFF)
  target_compile_options(${target} PRIVATE -Wall -Wextra)
  if(MOMP_WERROR)
    target_compile_options(${target} PRIVATE -Werror)
  endif()
  if(MOMP_SANITIZE)
    target_compile_options(${target} PUBLIC -fsanitize=${MOMP_SANITIZE} -fno-omit-frame-pointer
                           -fno-sanitize-recover=all)
    target_link_options(${target} PUBLIC -fsanitize=${MOMP_SANITIZE})
  endif()
endfunction()
