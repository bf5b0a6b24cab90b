// torch's current CUDA stream and the device's free memory, kept in their own file so that
// only this file needs torch's CUDA headers.
#include <c10/cuda/CUDAGuard.h>
#include <c10/cuda/CUDAStream.h>
#include <cuda_runtime_api.h>

#include <cstdint>

namespace galopp {

void* current_cuda_stream(int device_index) {
  return static_cast<void*>(c10::cuda::getCurrentCUDAStream(device_index).stream());
}

int64_t cuda_free_bytes(int device_index) {
  const c10::cuda::CUDAGuard guard(static_cast<c10::DeviceIndex>(device_index));
  size_t free = 0, total = 0;
  if (cudaMemGetInfo(&free, &total) != cudaSuccess) {
    (void)cudaGetLastError();  // leave no sticky error for the next call
    return -1;
  }
  return static_cast<int64_t>(free);
}

}  // namespace galopp
