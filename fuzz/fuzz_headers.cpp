// libFuzzer target for the tools' header check: any bytes, as a PCD or a PLY, must end in a
// refusal (Failure) or facts whose sizes the file can hold, never a crash or a sanitizer report.
//   cmake -S . -B build-fuzz -DCMAKE_CXX_COMPILER=clang++ -DPCL_RIBBONS_BUILD_FUZZ=ON
//   cmake --build build-fuzz --target fuzz_headers && build-fuzz/fuzz/fuzz_headers
//   -max_total_time=60
#include <cstddef>
#include <cstdint>
#include <string_view>

#include "app_common.h"
#include "input_check.h"

extern "C" int
LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size)
{
  const std::string_view bytes(reinterpret_cast<const char*>(data), size);
  for (int ply = 0; ply < 2; ++ply) {
    try {
      const ribbons_app::HeaderFacts f =
        ply ? ribbons_app::checkPLYHeader(bytes, size) : ribbons_app::checkPCDHeader(bytes, size);
      // What a header is allowed to promise: no more than the file's bytes can back.
      if (!ply && f.points > 0 && f.point_bytes == 0)
        __builtin_trap();
    } catch (const ribbons_app::Failure&) {
    }
  }
  return 0;
}
