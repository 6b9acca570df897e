/* The part of IceT 2.x's developer state API that numacomp's IceT layer honours.
 *
 * IceT programs and tests set ICET_MAGIC_K and ICET_MAX_IMAGE_SPLIT with icetStateSetInteger (or
 * with the environment variables of the same names, read when a context is created). Every other
 * state variable is kept by the layer itself; setting it here raises ICET_INVALID_OPERATION. */
#ifndef __IceTDevState_h
#define __IceTDevState_h

#include <IceT.h>

#ifdef __cplusplus
extern "C" {
#endif

ICET_EXPORT void icetStateSetInteger(IceTEnum pname, IceTInt value);
ICET_EXPORT void icetStateSetIntegerv(IceTEnum pname, IceTSizeType num_entries,
                                      const IceTInt* data);

#ifdef __cplusplus
}
#endif

#endif /* __IceTDevState_h */
