#include "vectors_core.h"

__attribute__((section(".isr_vector"), used)) void (*const rip_vectors[16])(void) = {RIP_CORE_VECTORS};
