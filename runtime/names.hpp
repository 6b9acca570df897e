// The names of an enum's values, in the order of the values: to_string and parse from one table,
// so a name is written once and every parse error lists the same choices.
#pragma once

#include <cstddef>
#include <string>
#include <string_view>

#include "runtime/error.hpp"

namespace numacomp {

template <class E, std::size_t N>
std::string_view name_of(E e, const std::string_view (&names)[N]) {
  const auto i = static_cast<std::size_t>(e);
  return i < N ? names[i] : std::string_view("invalid");
}

// The value named `s`; otherwise Error "unknown <what> '<s>' (expected a, b or c)".
template <class E, std::size_t N>
E parse_name(std::string_view s, const std::string_view (&names)[N], std::string_view what) {
  for (std::size_t i = 0; i < N; ++i)
    if (s == names[i]) return static_cast<E>(i);
  std::string choices;
  for (std::size_t i = 0; i < N; ++i) {
    if (i > 0) choices += i + 1 == N ? " or " : ", ";
    choices += names[i];
  }
  throw Error("unknown " + std::string(what) + " '" + std::string(s) + "' (expected " + choices +
              ")");
}

}  // namespace numacomp

// Defines `std::string_view to_string(E)` and `E PARSE(std::string_view)` (in the enclosing
// namespace) from the names of E's values in order; WHAT names the kind in parse errors.
#define NUMACOMP_ENUM_NAMES(E, PARSE, WHAT, ...)               \
  std::string_view to_string(E e) {                            \
    static constexpr std::string_view names[] = {__VA_ARGS__}; \
    return ::numacomp::name_of(e, names);                      \
  }                                                            \
  E PARSE(std::string_view s) {                                \
    static constexpr std::string_view names[] = {__VA_ARGS__}; \
    return ::numacomp::parse_name<E>(s, names, WHAT);          \
  }
