// The IceT layer's state calls (icet/include/IceT.h, IceTDevState.h) with enums and values from
// the bytes, in a one-rank MPI program: every call must either act or raise an IceT error
// (icetGetError), never crash, read or write outside its arguments. Each input runs in a fresh
// context, so an input replays alone. The get calls are given room for far more entries than
// any state variable of a one-rank context holds.
#include <mpi.h>

#include <IceT.h>
#include <IceTDevState.h>
#include <IceTMPI.h>

#include <cstddef>
#include <cstdint>
#include <cstring>
#include <vector>

#include "fuzz_bytes.hpp"

namespace {

using Bytes = FuzzBytes;

// Mostly enums near the state ranges IceT uses, sometimes any 32-bit value.
IceTEnum pick_enum(Bytes& in) {
  static const IceTEnum known[] = {ICET_MAGIC_K,           ICET_MAX_IMAGE_SPLIT,
                                   ICET_NUM_TILES,         ICET_TILE_VIEWPORTS,
                                   ICET_COMPOSITE_ORDER,   ICET_PROCESS_ORDERS,
                                   ICET_STRATEGY,          ICET_SINGLE_IMAGE_STRATEGY,
                                   ICET_ORDERED_COMPOSITE, NUMACOMP_ICET_NUM_ROUNDS,
                                   NUMACOMP_ICET_K_VECTOR, NUMACOMP_ICET_FOLDED_RANKS,
                                   ICET_STATE_ENGINE_END,  ICET_STATE_ENABLE_END};
  const std::uint32_t sel = in.take(1);
  if (sel < 96) return known[sel % (sizeof known / sizeof known[0])];
  if (sel < 224) return in.take(2) % (ICET_STATE_ENGINE_END + 16);
  return in.take(4);
}

IceTInt pick_int(Bytes& in) {
  const std::uint32_t sel = in.take(1);
  if (sel < 160) return static_cast<IceTInt>(sel % 20) - 4;
  return static_cast<IceTInt>(in.take(4));
}

}  // namespace

extern "C" int LLVMFuzzerInitialize(int* argc, char*** argv) {
  MPI_Init(argc, argv);
  return 0;
}

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  Bytes in{data, size};
  IceTCommunicator comm = icetCreateMPICommunicator(MPI_COMM_WORLD);
  IceTContext context = icetCreateContext(comm);
  icetDiagnostics(ICET_DIAG_OFF);
  constexpr std::size_t kRoom = 4096;
  std::vector<IceTDouble> d(kRoom);
  std::vector<IceTFloat> f(kRoom);
  std::vector<IceTInt> i(kRoom);
  std::vector<IceTBoolean> b(kRoom);
  std::vector<IceTEnum> e(kRoom);
  std::vector<IceTBitField> bits(kRoom);
  IceTVoid* ptr = nullptr;
  for (int ops = 0; in.n && ops < 64; ++ops) {
    const std::uint32_t op = in.take(1) % 20;
    switch (op) {
      case 0:
        icetStateSetInteger(pick_enum(in), pick_int(in));
        break;
      case 1: {
        const IceTEnum pname = pick_enum(in);
        const IceTInt count = pick_int(in);
        std::vector<IceTInt> values(count > 0 && count < 64 ? count : 0);
        for (auto& v : values) v = pick_int(in);
        icetStateSetIntegerv(pname, count > 0 && count < 64 ? count : 0, values.data());
        break;
      }
      case 2:
        icetGetDoublev(pick_enum(in), d.data());
        break;
      case 3:
        icetGetFloatv(pick_enum(in), f.data());
        break;
      case 4:
        icetGetIntegerv(pick_enum(in), i.data());
        break;
      case 5:
        icetGetBooleanv(pick_enum(in), b.data());
        break;
      case 6:
        icetGetEnumv(pick_enum(in), e.data());
        break;
      case 7:
        icetGetBitFieldv(pick_enum(in), bits.data());
        break;
      case 8:
        icetGetPointerv(pick_enum(in), &ptr);
        break;
      case 9:
        icetEnable(pick_enum(in));
        break;
      case 10:
        icetDisable(pick_enum(in));
        break;
      case 11:
        (void)icetIsEnabled(pick_enum(in));
        break;
      case 12:
        icetStrategy(in.take(1) < 200 ? ICET_STRATEGY_DIRECT + in.take(1) % 6 : in.take(4));
        break;
      case 13:
        icetSingleImageStrategy(
            in.take(1) < 200 ? ICET_SINGLE_IMAGE_STRATEGY_AUTOMATIC + in.take(1) % 7 : in.take(4));
        break;
      case 14:
        icetCompositeMode(in.take(1) < 200 ? ICET_COMPOSITE_MODE_Z_BUFFER + in.take(1) % 3
                                           : in.take(4));
        break;
      case 15:
        icetSetColorFormat(ICET_IMAGE_COLOR_NONE + in.take(1) % 5);
        icetSetDepthFormat(ICET_IMAGE_DEPTH_NONE + in.take(1) % 3);
        break;
      case 16: {
        const IceTInt x = pick_int(in), y = pick_int(in);
        const IceTInt w = pick_int(in), h = pick_int(in);
        if (in.take(1) & 1) icetResetTiles();
        icetAddTile(x, y, w, h, pick_int(in));
        break;
      }
      case 17:
        icetPhysicalRenderSize(pick_int(in), pick_int(in));
        break;
      case 18: {
        IceTInt order[1] = {pick_int(in)};
        icetCompositeOrder(order);
        break;
      }
      case 19:
        (void)icetGetStrategyName();
        (void)icetGetSingleImageStrategyName();
        (void)numacompIcetGetScheduleName();
        break;
    }
    (void)icetGetError();
  }
  icetDestroyContext(context);
  icetDestroyMPICommunicator(comm);
  return 0;
}
