/* Sections for the Cortex-M4 boards; the board's linker script defines the FLASH and RAM regions and
 * STACK_SIZE, then includes this file. The stack is a .bss-like section so RAM use counts it. */
ENTRY(Reset_Handler)

SECTIONS
{
    .isr_vector : { KEEP(*(.isr_vector)) } > FLASH
    .text : {
        *(.text*)
        *(.rodata*)
        . = ALIGN(4);
        KEEP(*(.init)) KEEP(*(.fini))
        __preinit_array_start = .; KEEP(*(.preinit_array*)) __preinit_array_end = .;
        __init_array_start = .; KEEP(*(SORT(.init_array.*))) KEEP(*(.init_array*)) __init_array_end = .;
        __fini_array_start = .; KEEP(*(SORT(.fini_array.*))) KEEP(*(.fini_array*)) __fini_array_end = .;
    } > FLASH
    .ARM.exidx : { *(.ARM.exidx* .gnu.linkonce.armexidx.*) } > FLASH
    . = ALIGN(4);
    _sidata = LOADADDR(.data);
    .data : { _sdata = .; *(.data*) . = ALIGN(4); _edata = .; } > RAM AT > FLASH
    .bss (NOLOAD) : { _sbss = .; __bss_start__ = .; *(.bss*) *(COMMON) . = ALIGN(4); _ebss = .; __bss_end__ = .; } > RAM
    /* newlib's semihosting libraries (unit-test images only) look for a heap after the stack. */
    .heap (NOLOAD) : { . = ALIGN(8); end = .; __end__ = .; . = . + HEAP_SIZE; __HeapLimit = .; } > RAM
    /* 32-byte aligned: its lowest 32 bytes can be an MPU guard region (rip_stack_guard_init). */
    .stack (NOLOAD) : { . = ALIGN(32); _sstack = .; . = . + STACK_SIZE; _estack = .; __stack = .; } > RAM
}
