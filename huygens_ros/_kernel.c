int huygens_kernel_version(void) { return 1; }
