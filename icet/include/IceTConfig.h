/* IceT 2.x configuration header, as provided by numacomp's IceT-compatible layer.
 *
 * IceT generates this file at build time; numacomp provides a fixed one with the same names so
 * that code which includes <IceTConfig.h> (directly or through <IceT.h>) builds unchanged. The
 * basic types are the fixed-width C99 types IceT's build picks on every supported platform. */
#ifndef __IceTConfig_h
#define __IceTConfig_h

#include <stddef.h>
#include <stdint.h>

#define ICET_MAJOR_VERSION 2
#define ICET_MINOR_VERSION 1
#define ICET_PATCH_VERSION 0
#define ICET_VERSION "2.1.0"

/* Lets a program tell numacomp's layer from Kitware's IceT at compile time. */
#define NUMACOMP_ICET 1

/* The IceT build options this layer corresponds to: MPI, no OpenGL layers. */
#define ICET_USE_MPI
#undef ICET_USE_OPENGL
#undef ICET_USE_OPENGL3

/* Default radix-k factor and image split limit, as in IceT's default configuration. */
#define ICET_MAGIC_K_DEFAULT 8
#define ICET_MAX_IMAGE_SPLIT_DEFAULT 512

typedef int8_t IceTInt8;
typedef uint8_t IceTUnsignedInt8;
typedef int16_t IceTInt16;
typedef uint16_t IceTUnsignedInt16;
typedef int32_t IceTInt32;
typedef uint32_t IceTUnsignedInt32;
typedef int64_t IceTInt64;
typedef uint64_t IceTUnsignedInt64;
typedef float IceTFloat32;
typedef double IceTFloat64;
typedef intptr_t IceTPointerArithmetic;

#if defined(_WIN32) && defined(NUMACOMP_ICET_SHARED)
#define ICET_EXPORT __declspec(dllimport)
#elif defined(__GNUC__)
#define ICET_EXPORT __attribute__((visibility("default")))
#else
#define ICET_EXPORT
#endif
#define ICET_STRATEGY_EXPORT ICET_EXPORT
#define ICET_MPI_EXPORT ICET_EXPORT

#endif /* __IceTConfig_h */
