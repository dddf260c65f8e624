# powerflex_set_warnings(target): the warning set for our own targets only.
# Generated code (fastddsgen) and third-party headers are exempt.
function(powerflex_set_warnings target)
  target_compile_options(${target} PRIVATE
    -Wall -Wextra -Wpedantic -Wshadow -Wconversion -Wno-sign-conversion
    $<$<BOOL:${POWERFLEX_WERROR}>:-Werror>)
endfunction()
