// torch's current CUDA stream, kept in its own file so that only this file needs torch's
// CUDA headers.
#include <c10/cuda/CUDAStream.h>

namespace galopp {

void* current_cuda_stream(int device_index) {
  return static_cast<void*>(c10::cuda::getCurrentCUDAStream(device_index).stream());
}

}  // namespace galopp
