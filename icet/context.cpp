// Contexts, state, diagnostics, tiles, formats and strategies of the IceT 2.x layer.
#include <IceTDevState.h>

#include <algorithm>
#include <chrono>
#include <climits>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <new>

#include "icet/context.hpp"
#include "runtime/config.hpp"
#include "runtime/error.hpp"

namespace numacomp::icet {

namespace {

Context* g_current = nullptr;

// IceT keeps one error code per process, not per context.
IceTEnum g_error = ICET_NO_ERROR;
IceTBitField g_error_level = 0;

std::string hex(IceTEnum v) {
  char buf[16];
  std::snprintf(buf, sizeof buf, "0x%X", static_cast<unsigned>(v));
  return buf;
}

bool valid_si_strategy(IceTEnum s) {
  switch (s) {
    case ICET_SINGLE_IMAGE_STRATEGY_AUTOMATIC:
    case ICET_SINGLE_IMAGE_STRATEGY_BSWAP:
    case ICET_SINGLE_IMAGE_STRATEGY_TREE:
    case ICET_SINGLE_IMAGE_STRATEGY_RADIXK:
    case ICET_SINGLE_IMAGE_STRATEGY_RADIXKR:
    case ICET_SINGLE_IMAGE_STRATEGY_BSWAP_FOLDING:
      return true;
    default:
      return false;
  }
}

bool valid_strategy(IceTEnum s) {
  switch (s) {
    case ICET_STRATEGY_DIRECT:
    case ICET_STRATEGY_SEQUENTIAL:
    case ICET_STRATEGY_SPLIT:
    case ICET_STRATEGY_REDUCE:
    case ICET_STRATEGY_VTREE:
      return true;
    default:
      return false;
  }
}

void check_not_drawing(const Context& c, const char* what) {
  if (c.is_drawing)
    fail(ICET_INVALID_OPERATION, std::string("cannot ") + what +
                                     " while a frame is being drawn (called from a draw "
                                     "callback?); call it before icetDrawFrame");
}

void set_defaults(Context& c) {
  c.composite_order.resize(static_cast<std::size_t>(c.size));
  for (int i = 0; i < c.size; ++i) c.composite_order[static_cast<std::size_t>(i)] = i;
  c.enabled.fill(false);
  for (IceTEnum e : {ICET_FLOATING_VIEWPORT, ICET_COMPOSITE_ONE_BUFFER, ICET_INTERLACE_IMAGES,
                     ICET_COLLECT_IMAGES})
    c.enabled[e - ICET_STATE_ENABLE_START] = true;
  // IceT reads these two from the environment when a context is created; so does numacomp. This
  // is the only place IceT checks them: an invalid value raises ICET_INVALID_VALUE and the
  // default stays (icetStateSetInteger stores any value).
  const Config& env = Config::environment();
  if (const auto& k = env.icet_magic_k) {
    const int v = std::atoi(k->c_str());
    if (v > 1)
      c.magic_k = v;
    else
      raise_error(
          ICET_INVALID_VALUE,
          "environment variable ICET_MAGIC_K must be an integer greater than 1, not '" + *k + "'");
  }
  if (const auto& s = env.icet_max_image_split) {
    const int v = std::atoi(s->c_str());
    if (v > 0)
      c.max_image_split = v;
    else
      raise_error(ICET_INVALID_VALUE,
                  "environment variable ICET_MAX_IMAGE_SPLIT must be an integer greater than 0, "
                  "not '" +
                      *s + "'");
  }
  const double identity[16] = {1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1};
  std::copy(identity, identity + 16, c.projection.begin());
  std::copy(identity, identity + 16, c.modelview.begin());
}

// A state variable, typed as IceT stores it: integers (also enums and booleans) or reals.
struct StateValue {
  IceTEnum type = ICET_NULL;
  std::vector<std::int64_t> i;
  std::vector<double> d;
  std::vector<IceTVoid*> p;
};

StateValue ints(std::vector<std::int64_t> v) {
  return {ICET_INT, std::move(v), {}, {}};
}
StateValue one_int(std::int64_t v) {
  return ints({v});
}
StateValue enum_value(IceTEnum v) {
  return one_int(static_cast<IceTInt>(v));
}
StateValue booleans(std::vector<std::int64_t> v) {
  return {ICET_BOOLEAN, std::move(v), {}, {}};
}
StateValue one_bool(bool v) {
  return booleans({v ? 1 : 0});
}
StateValue doubles(std::vector<double> v) {
  return {ICET_DOUBLE, {}, std::move(v), {}};
}
StateValue floats(const std::array<float, 4>& v) {
  return {ICET_FLOAT, {}, std::vector<double>(v.begin(), v.end()), {}};
}
StateValue one_pointer(IceTVoid* v) {
  return {ICET_POINTER, {}, {}, {v}};
}
template <class T>
StateValue int_list(const T& v) {
  return ints(std::vector<std::int64_t>(v.begin(), v.end()));
}

StateValue lookup(const Context& c, IceTEnum pname) {
  const Display d = display_of(c.tiles, c.rank);
  switch (pname) {
    case ICET_DIAGNOSTIC_LEVEL:
      return one_int(static_cast<IceTInt>(c.diag_level));
    case ICET_RANK:
      return one_int(c.rank);
    case ICET_NUM_PROCESSES:
      return one_int(c.size);
    case ICET_BACKGROUND_COLOR:
      return floats(c.background);
    case ICET_BACKGROUND_COLOR_WORD:
      return one_int(c.background_word);
    case ICET_PHYSICAL_RENDER_WIDTH:
      return one_int(c.physical_width);
    case ICET_PHYSICAL_RENDER_HEIGHT:
      return one_int(c.physical_height);
    case ICET_COLOR_FORMAT:
      return enum_value(c.color_format);
    case ICET_DEPTH_FORMAT:
      return enum_value(c.depth_format);
    case ICET_NUM_TILES:
      return one_int(static_cast<std::int64_t>(c.tiles.size()));
    case ICET_TILE_VIEWPORTS: {
      std::vector<std::int64_t> v;
      for (const Tile& t : c.tiles) v.insert(v.end(), {t.x, t.y, t.width, t.height});
      return ints(std::move(v));
    }
    case ICET_GLOBAL_VIEWPORT:
      return ints({d.x, d.y, d.width, d.height});
    case ICET_TILE_MAX_WIDTH:
      return one_int(d.max_width);
    case ICET_TILE_MAX_HEIGHT:
      return one_int(d.max_height);
    case ICET_DISPLAY_NODES: {
      std::vector<std::int64_t> v;
      for (const Tile& t : c.tiles) v.push_back(t.display_rank);
      return ints(std::move(v));
    }
    case ICET_TILE_DISPLAYED:
      return one_int(d.displayed);
    case ICET_TILE_PROJECTIONS: {
      std::vector<double> v;
      for (const Tile& t : c.tiles) {
        const auto m = tile_projection(d, t);
        v.insert(v.end(), m.begin(), m.end());
      }
      return doubles(std::move(v));
    }
    case ICET_GEOMETRY_BOUNDS:
      return doubles(c.bounds);
    case ICET_NUM_BOUNDING_VERTS:
      return one_int(static_cast<std::int64_t>(c.bounds.size() / 3));
    case ICET_STRATEGY:
      return enum_value(c.strategy);
    case ICET_SINGLE_IMAGE_STRATEGY:
      return enum_value(c.si_strategy);
    case ICET_COMPOSITE_MODE:
      return enum_value(c.composite_mode);
    case ICET_COMPOSITE_ORDER:
      return int_list(c.composite_order);
    case ICET_PROCESS_ORDERS: {
      std::vector<std::int64_t> pos(c.composite_order.size());
      for (std::size_t i = 0; i < c.composite_order.size(); ++i)
        pos[static_cast<std::size_t>(c.composite_order[i])] = static_cast<std::int64_t>(i);
      return ints(std::move(pos));
    }
    case ICET_STRATEGY_SUPPORTS_ORDERING:
      // Every numacomp schedule keeps the visibility order (groups are contiguous runs of it).
      return one_bool(true);
    case ICET_DATA_REPLICATION_GROUP:
      return one_int(c.rank);
    case ICET_DATA_REPLICATION_GROUP_SIZE:
      return one_int(1);
    case ICET_FRAME_COUNT:
      return one_int(c.frame_count);
    case ICET_MAGIC_K:
      return one_int(c.magic_k);
    case ICET_MAX_IMAGE_SPLIT:
      return one_int(c.max_image_split);
    case ICET_DRAW_FUNCTION:
      return one_pointer(reinterpret_cast<IceTVoid*>(c.draw_callback));
    case ICET_RENDER_LAYER_DESTRUCTOR:
      return one_pointer(nullptr);
    case ICET_IS_DRAWING_FRAME:
      return one_bool(c.is_drawing);
    case ICET_PROJECTION_MATRIX:
      return doubles(std::vector<double>(c.projection.begin(), c.projection.end()));
    case ICET_MODELVIEW_MATRIX:
      return doubles(std::vector<double>(c.modelview.begin(), c.modelview.end()));
    case ICET_CONTAINED_VIEWPORT:
      return int_list(c.contained_viewport);
    case ICET_NEAR_DEPTH:
      return doubles({c.near_depth});
    case ICET_FAR_DEPTH:
      return doubles({c.far_depth});
    case ICET_NUM_CONTAINED_TILES:
      return one_int(std::count(c.contained_tiles.begin(), c.contained_tiles.end(), 1));
    case ICET_CONTAINED_TILES_LIST: {
      std::vector<std::int64_t> v;
      for (std::size_t i = 0; i < c.contained_tiles.size(); ++i)
        if (c.contained_tiles[i]) v.push_back(static_cast<std::int64_t>(i));
      return ints(std::move(v));
    }
    case ICET_CONTAINED_TILES_MASK:
      return booleans(
          std::vector<std::int64_t>(c.contained_tiles.begin(), c.contained_tiles.end()));
    case ICET_NEED_BACKGROUND_CORRECTION:
      return one_bool(c.need_background_correction);
    case ICET_TRUE_BACKGROUND_COLOR:
      return floats(c.true_background);
    case ICET_TRUE_BACKGROUND_COLOR_WORD:
      return one_int(c.true_background_word);
    case ICET_VALID_PIXELS_TILE:
      return one_int(c.valid_tile);
    case ICET_VALID_PIXELS_OFFSET:
      return one_int(c.valid_offset);
    case ICET_VALID_PIXELS_NUM:
      return one_int(c.valid_num);
    case ICET_RENDERED_VIEWPORT:
      return int_list(c.rendered_viewport);
    case ICET_PRE_RENDERED:
      return one_bool(c.pre_rendered);
    case ICET_RENDER_TIME:
      return doubles({c.timing.render});
    case ICET_BUFFER_READ_TIME:
      return doubles({c.timing.buffer_read});
    case ICET_BUFFER_WRITE_TIME:
    case ICET_COMPRESS_TIME:  // numacomp sends dense pixel ranges: nothing is compressed
    case ICET_INTERLACE_TIME:
      return doubles({0.0});
    case ICET_BLEND_TIME:
      return doubles({c.timing.blend});
    case ICET_COMPOSITE_TIME:
      return doubles({c.timing.composite});
    case ICET_COLLECT_TIME:
      return doubles({c.timing.collect});
    case ICET_TOTAL_DRAW_TIME:
      return doubles({c.timing.total_draw});
    case ICET_BYTES_SENT:
      // 64-bit: exact through icetGetDoublev up to 2^53; icetGetIntegerv saturates at 2^31 - 1.
      return one_int(static_cast<std::int64_t>(c.timing.bytes_sent));
    case NUMACOMP_ICET_NUM_ROUNDS:
      return one_int(static_cast<std::int64_t>(resolve_schedule(c).k.size()));
    case NUMACOMP_ICET_K_VECTOR:
      return int_list(resolve_schedule(c).k);
    case NUMACOMP_ICET_FOLDED_RANKS:
      return one_int(resolve_schedule(c).folded);
    default:
      break;
  }
  if (pname >= ICET_STATE_ENABLE_START && pname < ICET_STATE_ENABLE_END)
    return one_bool(c.is_enabled(pname));
  fail(ICET_INVALID_ENUM, "no such parameter, " + hex(pname));
}

// IceT converts state values between types with C casts; numacomp saturates instead of wrapping
// so an out-of-range value (ICET_BYTES_SENT beyond 2^31) reads as the nearest representable one.
IceTInt to_int(std::int64_t v) {
  return static_cast<IceTInt>(std::clamp<std::int64_t>(v, INT32_MIN, INT32_MAX));
}
IceTInt to_int(double v) {
  if (std::isnan(v)) return 0;
  return static_cast<IceTInt>(
      std::clamp(v, static_cast<double>(INT32_MIN), static_cast<double>(INT32_MAX)));
}

template <class T, class F>
void copy_out(IceTEnum pname, T* params, F convert) {
  Context& c = require_current();
  const StateValue v = lookup(c, pname);
  if (params == nullptr)
    fail(ICET_INVALID_VALUE, "null pointer passed to icetGet* for " + hex(pname));
  if (v.type == ICET_POINTER) fail(ICET_BAD_CAST, "could not cast value for " + hex(pname));
  if (v.type == ICET_INT || v.type == ICET_BOOLEAN)
    for (std::size_t i = 0; i < v.i.size(); ++i) params[i] = convert(v.i[i]);
  else
    for (std::size_t i = 0; i < v.d.size(); ++i) params[i] = convert(v.d[i]);
}

template <class T>
void copy_out_enum(IceTEnum pname, T* params) {
  Context& c = require_current();
  const StateValue v = lookup(c, pname);
  if (params == nullptr)
    fail(ICET_INVALID_VALUE, "null pointer passed to icetGet* for " + hex(pname));
  if (v.type != ICET_INT && v.type != ICET_BOOLEAN)
    fail(ICET_BAD_CAST, "floating point values cannot be enumerations (" + hex(pname) + ")");
  for (std::size_t i = 0; i < v.i.size(); ++i)
    params[i] = static_cast<T>(static_cast<IceTUInt>(to_int(v.i[i])));
}

}  // namespace

[[noreturn]] void fail(IceTEnum code, const std::string& message) {
  throw IcetError(code, message);
}

void raise(IceTEnum code, IceTBitField level, const std::string& message) noexcept {
  // The rule of IceT's diagnostics.c: keep the first error, unless a more severe one follows.
  if (g_error == ICET_NO_ERROR || level < g_error_level) {
    g_error = code;
    g_error_level = level;
  }
  const Context* c = g_current;
  if (c == nullptr) {
    // No context, so no diagnostic level: errors and warnings go to standard error.
    std::fprintf(stderr, "ICET:%s: %s\n", level == ICET_DIAG_ERRORS ? "ERROR" : "WARNING",
                 message.c_str());
    return;
  }
  if ((c->diag_level & level) != level) return;
  char prefix[32];
  if (c->diag_level & ICET_DIAG_ALL_NODES)
    std::snprintf(prefix, sizeof prefix, "ICET,%d:", c->rank);
  else if (c->rank == 0)
    std::snprintf(prefix, sizeof prefix, "ICET:");
  else
    return;
  const char* kind = (level & 0xFF) == ICET_DIAG_ERRORS     ? "ERROR:"
                     : (level & 0xFF) == ICET_DIAG_WARNINGS ? "WARNING:"
                                                            : "DEBUG:";
  // IceT prints its diagnostics on standard output.
  std::printf("%s%s %s\n", prefix, kind, message.c_str());
  std::fflush(stdout);
}

void debug(const std::string& message) noexcept {
  const Context* c = g_current;
  if (c == nullptr || (c->diag_level & ICET_DIAG_DEBUG) != ICET_DIAG_DEBUG) return;
  raise(ICET_NO_ERROR, ICET_DIAG_DEBUG, message);
}

IceTEnum code_of(const std::exception& e) noexcept {
  if (const auto* ie = dynamic_cast<const IcetError*>(&e)) return ie->code();
  if (dynamic_cast<const std::bad_alloc*>(&e)) return ICET_OUT_OF_MEMORY;
  if (dynamic_cast<const numacomp::Error*>(&e)) return ICET_INVALID_VALUE;
  return ICET_SANITY_CHECK_FAIL;
}

void raise_current_exception() noexcept {
  try {
    throw;
  } catch (const std::bad_alloc&) {
    raise_error(ICET_OUT_OF_MEMORY, "out of memory");
  } catch (const std::exception& e) {
    raise_error(code_of(e), e.what());
  } catch (...) {
    raise_error(ICET_SANITY_CHECK_FAIL, "unknown internal error");
  }
}

Context* current() noexcept {
  return g_current;
}

Context& require_current() {
  if (g_current == nullptr)
    fail(ICET_INVALID_OPERATION, "no IceT context is current; call icetCreateContext first");
  return *g_current;
}

Display display_of(const std::vector<Tile>& tiles, int rank) {
  Display d;
  if (tiles.empty()) return d;
  std::int64_t x0 = tiles[0].x, y0 = tiles[0].y, x1 = x0, y1 = y0;
  for (std::size_t i = 0; i < tiles.size(); ++i) {
    const Tile& t = tiles[i];
    x0 = std::min<std::int64_t>(x0, t.x);
    y0 = std::min<std::int64_t>(y0, t.y);
    x1 = std::max<std::int64_t>(x1, static_cast<std::int64_t>(t.x) + t.width);
    y1 = std::max<std::int64_t>(y1, static_cast<std::int64_t>(t.y) + t.height);
    d.max_width = std::max(d.max_width, t.width);
    d.max_height = std::max(d.max_height, t.height);
    if (t.display_rank == rank) d.displayed = static_cast<IceTInt>(i);
  }
  d.x = static_cast<IceTInt>(x0);
  d.y = static_cast<IceTInt>(y0);
  d.width = static_cast<IceTInt>(x1 - x0);
  d.height = static_cast<IceTInt>(y1 - y0);
  return d;
}

std::array<double, 16> viewport_projection(const Display& d, std::int64_t x, std::int64_t y,
                                           std::int64_t width, std::int64_t height) {
  // Normalised x in [-1, 1] spans the global viewport: pixel px = gx + (x + 1) gw / 2. The
  // region's own normalised coordinate is 2 (px - x) / width - 1.
  std::array<double, 16> m{};
  const double gw = d.width, gh = d.height;
  m[0] = gw / static_cast<double>(width);
  m[5] = gh / static_cast<double>(height);
  m[10] = 1;
  m[12] = (gw - 2.0 * static_cast<double>(x - d.x)) / static_cast<double>(width) - 1;
  m[13] = (gh - 2.0 * static_cast<double>(y - d.y)) / static_cast<double>(height) - 1;
  m[15] = 1;
  return m;
}

std::array<double, 16> tile_projection(const Display& d, const Tile& t) {
  return viewport_projection(d, t.x, t.y, t.width, t.height);
}

std::vector<int> radixk_factors(int n, int magic_k) {
  // A stored ICET_MAGIC_K below 2 cannot bound a round (every round has at least 2 partners, and
  // the search below would never end); the default is what the context had before the setting.
  if (magic_k < 2) magic_k = ICET_MAGIC_K_DEFAULT;
  std::vector<int> f;
  while (n > 1) {
    int k = 0;
    for (int t = std::min(magic_k, n); t >= 2 && k == 0; --t)
      if (n % t == 0) k = t;
    if (k == 0) {  // no factor up to magic_k: the smallest factor of n, a prime above magic_k
      k = n;
      for (int t = magic_k + 1; t * t <= n; ++t)
        if (n % t == 0) {
          k = t;
          break;
        }
    }
    f.push_back(k);
    n /= k;
  }
  return f;
}

Schedule resolve_schedule(const Context& c) {
  if (c.strategy == kStrategyUndefined)
    fail(ICET_INVALID_ENUM, "strategy not defined; use icetStrategy to set the strategy");
  Schedule s;
  auto single_image = [&] {
    switch (c.si_strategy) {
      case ICET_SINGLE_IMAGE_STRATEGY_AUTOMATIC:
        return Strategy{};
      case ICET_SINGLE_IMAGE_STRATEGY_RADIXK:
      case ICET_SINGLE_IMAGE_STRATEGY_RADIXKR:
        return Strategy{Strategy::Kind::radixk, radixk_factors(c.size, c.magic_k)};
      default:  // BSWAP, BSWAP_FOLDING and TREE: pairwise rounds k = [2, 2, ...], folding the rest
        return Strategy{Strategy::Kind::bswap, {}};
    }
  };
  switch (c.strategy) {
    case ICET_STRATEGY_SEQUENTIAL:
    case ICET_STRATEGY_REDUCE:
      s.strategy = single_image();  // each tile is the single-image strategy's job
      break;
    case ICET_STRATEGY_DIRECT:
    case ICET_STRATEGY_SPLIT:
      s.strategy = Strategy{Strategy::Kind::direct, {}};  // one round among all ranks, per tile
      break;
    default:  // ICET_STRATEGY_VTREE: a binary tree of pairwise exchanges
      s.strategy = Strategy{Strategy::Kind::bswap, {}};
      break;
  }
  s.k = resolve_k(s.strategy, c.size);
  int survivors = 1;
  for (int k : s.k) survivors *= k;
  s.folded = c.size - survivors;
  return s;
}

}  // namespace numacomp::icet

using namespace numacomp::icet;

extern "C" {

IceTDouble icetWallTime(void) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count();
}

IceTContext icetCreateContext(IceTCommunicator comm) {
  return guarded<IceTContext>(nullptr, [&]() -> IceTContext {
    const MPI_Comm mpi = mpi_comm_of(comm);
    if (mpi == MPI_COMM_NULL)
      fail(ICET_INVALID_VALUE,
           "icetCreateContext needs a communicator made by icetCreateMPICommunicator "
           "(numacomp composites over MPI)");
    auto c = std::make_unique<Context>();
    c->comm = comm->Duplicate(comm);
    c->mpi = mpi_comm_of(c->comm);
    MPI_Comm_rank(c->mpi, &c->rank);
    MPI_Comm_size(c->mpi, &c->size);
    g_current = c.get();
    set_defaults(*c);
    return reinterpret_cast<IceTContext>(c.release());
  });
}

void icetDestroyContext(IceTContext context) {
  guarded_void([&] {
    auto* c = reinterpret_cast<Context*>(context);
    if (c == nullptr || c->magic != Context::kMagic)
      fail(ICET_INVALID_VALUE, "icetDestroyContext: not a valid IceT context");
    if (g_current == c) g_current = nullptr;
    c->magic = 0;
    c->compositors.clear();  // frees their duplicate communicators before ours goes
    c->display_compositor.reset();
    IceTCommunicator comm = c->comm;
    delete c;
    if (comm) comm->Destroy(comm);
  });
}

IceTContext icetGetContext(void) {
  return reinterpret_cast<IceTContext>(g_current);
}

void icetSetContext(IceTContext context) {
  guarded_void([&] {
    auto* c = reinterpret_cast<Context*>(context);
    if (c != nullptr && c->magic != Context::kMagic)
      fail(ICET_INVALID_VALUE, "icetSetContext: not a valid IceT context");
    g_current = c;
  });
}

void icetCopyState(IceTContext dest, const IceTContext src) {
  guarded_void([&] {
    auto* d = reinterpret_cast<Context*>(dest);
    const auto* s = reinterpret_cast<const Context*>(src);
    if (d == nullptr || s == nullptr || d->magic != Context::kMagic || s->magic != Context::kMagic)
      fail(ICET_INVALID_VALUE, "icetCopyState: not a valid IceT context");
    if (d->size != s->size)
      fail(ICET_INVALID_VALUE, "icetCopyState: the contexts have different process counts");
    // As in IceT: everything but the process identity, the order and the frame's buffers.
    d->diag_level = s->diag_level;
    d->color_format = s->color_format;
    d->depth_format = s->depth_format;
    d->composite_mode = s->composite_mode;
    d->strategy = s->strategy;
    d->si_strategy = s->si_strategy;
    d->magic_k = s->magic_k;
    d->max_image_split = s->max_image_split;
    d->tiles = s->tiles;
    d->physical_width = s->physical_width;
    d->physical_height = s->physical_height;
    d->enabled = s->enabled;
    d->bounds = s->bounds;
    d->draw_callback = s->draw_callback;
  });
}

IceTEnum icetGetError(void) {
  const IceTEnum e = g_error;
  g_error = ICET_NO_ERROR;
  g_error_level = 0;
  return e;
}

void icetDiagnostics(IceTBitField mask) {
  guarded_void([&] { require_current().diag_level = mask; });
}

void icetResetTiles(void) {
  guarded_void([&] {
    Context& c = require_current();
    check_not_drawing(c, "reset tiles");
    c.tiles.clear();
  });
}

int icetAddTile(IceTInt x, IceTInt y, IceTSizeType width, IceTSizeType height, int display_rank) {
  return guarded(-1, [&] {
    Context& c = require_current();
    check_not_drawing(c, "add a tile");
    const std::string tile = "tile " + std::to_string(c.tiles.size());
    if (display_rank < 0 || display_rank >= c.size)
      fail(ICET_INVALID_VALUE, "icetAddTile: invalid display rank " + std::to_string(display_rank) +
                                   " for " + tile + " (there are " + std::to_string(c.size) +
                                   " processes)");
    // As in IceT: a process displays at most one tile.
    for (std::size_t i = 0; i < c.tiles.size(); ++i)
      if (c.tiles[i].display_rank == display_rank)
        fail(ICET_INVALID_VALUE, "icetAddTile: rank " + std::to_string(display_rank) +
                                     " is used for tiles " + std::to_string(i) + " and " +
                                     std::to_string(c.tiles.size()));
    if (width <= 0 || height <= 0)
      fail(ICET_INVALID_VALUE, "icetAddTile: the tile must be at least 1x1, not " +
                                   std::to_string(width) + "x" + std::to_string(height));
    c.tiles.push_back(Tile{x, y, width, height, display_rank});
    // As IceT does, the physical render size grows to hold the tile.
    c.physical_width = std::max(c.physical_width, width);
    c.physical_height = std::max(c.physical_height, height);
    return static_cast<int>(c.tiles.size() - 1);
  });
}

void icetPhysicalRenderSize(IceTInt width, IceTInt height) {
  guarded_void([&] {
    Context& c = require_current();
    check_not_drawing(c, "change the physical render size");
    c.physical_width = width;
    c.physical_height = height;
    const Display d = display_of(c.tiles, c.rank);
    if (!c.tiles.empty() && (width < d.max_width || height < d.max_height))
      raise_warning(ICET_INVALID_VALUE,
                    "physical render size " + std::to_string(width) + "x" + std::to_string(height) +
                        " is not large enough to render the " + std::to_string(d.max_width) + "x" +
                        std::to_string(d.max_height) + " tiles");
  });
}

void icetSetColorFormat(IceTEnum color_format) {
  guarded_void([&] {
    Context& c = require_current();
    check_not_drawing(c, "change the color format");
    switch (color_format) {
      case ICET_IMAGE_COLOR_RGBA_UBYTE:
      case ICET_IMAGE_COLOR_RGBA_FLOAT:
      case ICET_IMAGE_COLOR_RGB_FLOAT:
      case ICET_IMAGE_COLOR_NONE:
        c.color_format = color_format;
        return;
      default:
        fail(ICET_INVALID_ENUM, "invalid IceT color format " + hex(color_format));
    }
  });
}

void icetSetDepthFormat(IceTEnum depth_format) {
  guarded_void([&] {
    Context& c = require_current();
    check_not_drawing(c, "change the depth format");
    if (depth_format != ICET_IMAGE_DEPTH_FLOAT && depth_format != ICET_IMAGE_DEPTH_NONE)
      fail(ICET_INVALID_ENUM, "invalid IceT depth format " + hex(depth_format));
    c.depth_format = depth_format;
  });
}

void icetCompositeMode(IceTEnum mode) {
  guarded_void([&] {
    Context& c = require_current();
    check_not_drawing(c, "change the composite mode");
    if (mode != ICET_COMPOSITE_MODE_Z_BUFFER && mode != ICET_COMPOSITE_MODE_BLEND)
      fail(ICET_INVALID_ENUM, "invalid composite mode " + hex(mode));
    c.composite_mode = mode;
  });
}

void icetCompositeOrder(const IceTInt* process_ranks) {
  guarded_void([&] {
    Context& c = require_current();
    check_not_drawing(c, "change the composite order");
    if (process_ranks == nullptr) fail(ICET_INVALID_VALUE, "icetCompositeOrder: null order");
    std::vector<char> seen(static_cast<std::size_t>(c.size), 0);
    for (int i = 0; i < c.size; ++i) {
      const IceTInt r = process_ranks[i];
      if (r < 0 || r >= c.size || seen[static_cast<std::size_t>(r)]++)
        fail(ICET_INVALID_VALUE, "invalid composite order: entry " + std::to_string(i) + " is " +
                                     std::to_string(r) + "; the order must list every rank 0.." +
                                     std::to_string(c.size - 1) + " exactly once");
    }
    c.composite_order.assign(process_ranks, process_ranks + c.size);
  });
}

void icetDataReplicationGroup(IceTInt size, const IceTInt* processes) {
  guarded_void([&] {
    Context& c = require_current();
    if (size != 1 || processes == nullptr || processes[0] != c.rank)
      fail(ICET_INVALID_OPERATION,
           "numacomp's IceT layer does not support data replication groups; only the trivial "
           "group of the local process alone is accepted");
  });
}

void icetDataReplicationGroupColor(IceTInt color) {
  guarded_void([&] {
    Context& c = require_current();
    // Replication groups are the ranks sharing a colour: supported only when every colour is
    // unique, which takes a collective check.
    std::vector<IceTInt> all(static_cast<std::size_t>(c.size));
    MPI_Allgather(&color, 1, MPI_INT, all.data(), 1, MPI_INT, c.mpi);
    if (std::count(all.begin(), all.end(), color) != 1)
      fail(ICET_INVALID_OPERATION,
           "numacomp's IceT layer does not support data replication groups; colour " +
               std::to_string(color) + " is shared by several processes");
  });
}

void icetDrawCallback(IceTDrawCallbackType callback) {
  guarded_void([&] { require_current().draw_callback = callback; });
}

void icetStrategy(IceTEnum strategy) {
  guarded_void([&] {
    Context& c = require_current();
    check_not_drawing(c, "change the strategy");
    if (!valid_strategy(strategy)) fail(ICET_INVALID_ENUM, "invalid strategy " + hex(strategy));
    c.strategy = strategy;
  });
}

const char* icetGetStrategyName(void) {
  return guarded<const char*>(nullptr, []() -> const char* {
    switch (require_current().strategy) {
      case ICET_STRATEGY_DIRECT:
        return "Direct";
      case ICET_STRATEGY_SEQUENTIAL:
        return "Sequential";
      case ICET_STRATEGY_SPLIT:
        return "Split";
      case ICET_STRATEGY_REDUCE:
        return "Reduce";
      case ICET_STRATEGY_VTREE:
        return "Virtual Tree";
      default:  // as newer IceT: an error, and a printable name rather than NULL
        raise_error(ICET_INVALID_ENUM, "no strategy set; use icetStrategy to set the strategy");
        return "<Not Set>";
    }
  });
}

void icetSingleImageStrategy(IceTEnum strategy) {
  guarded_void([&] {
    Context& c = require_current();
    check_not_drawing(c, "change the single image strategy");
    if (!valid_si_strategy(strategy))
      fail(ICET_INVALID_ENUM, "invalid single image strategy " + hex(strategy));
    c.si_strategy = strategy;
  });
}

const char* icetGetSingleImageStrategyName(void) {
  return guarded<const char*>(nullptr, []() -> const char* {
    switch (require_current().si_strategy) {
      case ICET_SINGLE_IMAGE_STRATEGY_AUTOMATIC:
        return "Automatic";
      case ICET_SINGLE_IMAGE_STRATEGY_BSWAP:
        return "Binary Swap";
      case ICET_SINGLE_IMAGE_STRATEGY_TREE:
        return "Binary Tree";
      case ICET_SINGLE_IMAGE_STRATEGY_RADIXK:
        return "Radix-k";
      case ICET_SINGLE_IMAGE_STRATEGY_RADIXKR:
        return "Radix-kr";
      default:
        return "Folded Binary Swap";
    }
  });
}

const char* numacompIcetGetScheduleName(void) {
  return guarded<const char*>(nullptr, []() -> const char* {
    Context& c = require_current();
    const Schedule s = resolve_schedule(c);
    c.schedule_name = s.strategy.to_string();
    if (s.strategy.kind != numacomp::Strategy::Kind::radixk) {
      c.schedule_name += " (k=";
      for (std::size_t i = 0; i < s.k.size(); ++i) {
        if (i) c.schedule_name += ',';
        c.schedule_name += std::to_string(s.k[i]);
      }
      c.schedule_name += ")";
    }
    return c.schedule_name.c_str();
  });
}

void icetBoundingVertices(IceTInt size, IceTEnum type, IceTSizeType stride, IceTSizeType count,
                          const IceTVoid* pointer) {
  guarded_void([&] {
    Context& c = require_current();
    if (count <= 0 || pointer == nullptr) {  // icetBoundingVertices(0, ICET_VOID, 0, 0, NULL)
      c.bounds.clear();
      return;
    }
    if (size < 1 || size > 4)
      fail(ICET_INVALID_VALUE,
           "icetBoundingVertices: size must be 1 to 4, not " + std::to_string(size));
    std::size_t width = 0;
    switch (type) {
      case ICET_SHORT:
        width = sizeof(IceTShort);
        break;
      case ICET_INT:
        width = sizeof(IceTInt);
        break;
      case ICET_FLOAT:
        width = sizeof(IceTFloat);
        break;
      case ICET_DOUBLE:
        width = sizeof(IceTDouble);
        break;
      default:
        fail(ICET_INVALID_VALUE, "bad type " + hex(type) + " to icetBoundingVertices");
    }
    const std::size_t step = stride > 0 ? static_cast<std::size_t>(stride) : width * size;
    auto read = [&](const std::byte* p) -> double {
      switch (type) {
        case ICET_SHORT: {
          IceTShort v;
          std::memcpy(&v, p, sizeof v);
          return v;
        }
        case ICET_INT: {
          IceTInt v;
          std::memcpy(&v, p, sizeof v);
          return v;
        }
        case ICET_FLOAT: {
          IceTFloat v;
          std::memcpy(&v, p, sizeof v);
          return v;
        }
        default: {
          IceTDouble v;
          std::memcpy(&v, p, sizeof v);
          return v;
        }
      }
    };
    std::vector<double> verts(static_cast<std::size_t>(count) * 3, 0.0);
    const auto* base = static_cast<const std::byte*>(pointer);
    for (IceTSizeType i = 0; i < count; ++i) {
      const std::byte* v = base + static_cast<std::size_t>(i) * step;
      const double w = size == 4 ? read(v + 3 * width) : 1.0;  // homogeneous coordinates
      for (int j = 0; j < 3 && j < size; ++j)
        verts[static_cast<std::size_t>(i) * 3 + j] = read(v + j * width) / w;
    }
    c.bounds = std::move(verts);
  });
}

void icetBoundingBoxd(IceTDouble x_min, IceTDouble x_max, IceTDouble y_min, IceTDouble y_max,
                      IceTDouble z_min, IceTDouble z_max) {
  guarded_void([&] {
    Context& c = require_current();
    c.bounds.clear();
    for (int i = 0; i < 8; ++i)
      c.bounds.insert(c.bounds.end(),
                      {i & 4 ? x_max : x_min, i & 2 ? y_max : y_min, i & 1 ? z_max : z_min});
  });
}

void icetBoundingBoxf(IceTFloat x_min, IceTFloat x_max, IceTFloat y_min, IceTFloat y_max,
                      IceTFloat z_min, IceTFloat z_max) {
  icetBoundingBoxd(x_min, x_max, y_min, y_max, z_min, z_max);
}

void icetGetDoublev(IceTEnum pname, IceTDouble* params) {
  guarded_void([&] { copy_out(pname, params, [](auto v) { return static_cast<IceTDouble>(v); }); });
}

void icetGetFloatv(IceTEnum pname, IceTFloat* params) {
  guarded_void([&] { copy_out(pname, params, [](auto v) { return static_cast<IceTFloat>(v); }); });
}

void icetGetIntegerv(IceTEnum pname, IceTInt* params) {
  guarded_void([&] { copy_out(pname, params, [](auto v) { return to_int(v); }); });
}

void icetGetBooleanv(IceTEnum pname, IceTBoolean* params) {
  guarded_void([&] {
    copy_out(pname, params, [](auto v) -> IceTBoolean { return v != 0 ? ICET_TRUE : ICET_FALSE; });
  });
}

void icetGetEnumv(IceTEnum pname, IceTEnum* params) {
  guarded_void([&] { copy_out_enum(pname, params); });
}

void icetGetBitFieldv(IceTEnum pname, IceTBitField* params) {
  guarded_void([&] { copy_out_enum(pname, params); });
}

void icetGetPointerv(IceTEnum pname, IceTVoid** params) {
  guarded_void([&] {
    const StateValue v = lookup(require_current(), pname);
    if (v.type != ICET_POINTER) fail(ICET_BAD_CAST, "could not cast value for " + hex(pname));
    if (params == nullptr) fail(ICET_INVALID_VALUE, "null pointer passed to icetGetPointerv");
    std::copy(v.p.begin(), v.p.end(), params);
  });
}

void icetEnable(IceTEnum pname) {
  guarded_void([&] {
    Context& c = require_current();
    if (pname < ICET_STATE_ENABLE_START || pname >= ICET_STATE_ENABLE_END)
      fail(ICET_INVALID_VALUE, "bad value " + hex(pname) + " to icetEnable");
    c.enabled[pname - ICET_STATE_ENABLE_START] = true;
  });
}

void icetDisable(IceTEnum pname) {
  guarded_void([&] {
    Context& c = require_current();
    if (pname < ICET_STATE_ENABLE_START || pname >= ICET_STATE_ENABLE_END)
      fail(ICET_INVALID_VALUE, "bad value " + hex(pname) + " to icetDisable");
    c.enabled[pname - ICET_STATE_ENABLE_START] = false;
  });
}

IceTBoolean icetIsEnabled(IceTEnum pname) {
  return guarded<IceTBoolean>(ICET_FALSE, [&]() -> IceTBoolean {
    const Context& c = require_current();
    if (pname < ICET_STATE_ENABLE_START || pname >= ICET_STATE_ENABLE_END)
      fail(ICET_INVALID_VALUE, "bad value " + hex(pname) + " to icetIsEnabled");
    return c.is_enabled(pname) ? ICET_TRUE : ICET_FALSE;
  });
}

void icetStateSetInteger(IceTEnum pname, IceTInt value) {
  icetStateSetIntegerv(pname, 1, &value);
}

void icetStateSetIntegerv(IceTEnum pname, IceTSizeType num_entries, const IceTInt* data) {
  guarded_void([&] {
    Context& c = require_current();
    if (num_entries != 1 || data == nullptr)
      fail(ICET_INVALID_VALUE, "icetStateSetIntegerv: " + hex(pname) + " takes one value");
    // IceT stores whatever is set here and interprets it when it composites, and so does
    // numacomp (radixk_factors); only the environment variables are checked, at context creation.
    if (pname == ICET_MAGIC_K) {
      c.magic_k = data[0];
    } else if (pname == ICET_MAX_IMAGE_SPLIT) {
      c.max_image_split = data[0];
    } else {
      fail(ICET_INVALID_OPERATION,
           "numacomp's IceT layer keeps state " + hex(pname) +
               " itself; only ICET_MAGIC_K and ICET_MAX_IMAGE_SPLIT can be set directly");
    }
  });
}

}  // extern "C"
