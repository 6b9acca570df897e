// numacomp: collective sort-last image compositing. Include this for the whole C++ API.
#pragma once

#include "collectives/compositor.hpp"
#include "collectives/plan.hpp"
#include "runtime/error.hpp"
#include "runtime/image.hpp"
#include "runtime/operators.hpp"
#include "runtime/reference.hpp"
#include "transport/transport.hpp"
#ifdef NUMACOMP_HAVE_CUDA  // numacomp built with CUDA: images in GPU memory
#include "collectives/cuda/device.hpp"
#endif
