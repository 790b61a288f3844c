"""Pure numpy geometry kernels: transforms, camera projection, sampling, ray casting."""
