/*
 * Linker script for wnchl Cortex-M firmware (part of wnchl: c_runtime/cortex_m/mps2.ld).
 * qemu's mps2-an385 / an386 load the ELF in place into the 4 MB SSRAM at 0x0, so code,
 * constants, data and stack all live there. Flash / RAM figures come from the section
 * kinds (text + data / data + bss), not from where this script places them.
 */
ENTRY(Reset_Handler)

MEMORY
{
    SSRAM (rwx) : ORIGIN = 0x00000000, LENGTH = 0x00400000
}

SECTIONS
{
    .text :
    {
        KEEP(*(.vectors))
        *(.text*)
        KEEP(*(.init))
        KEEP(*(.fini))
        *(.rodata*)
        . = ALIGN(4);
        __preinit_array_start = .;
        KEEP(*(.preinit_array))
        __preinit_array_end = .;
        __init_array_start = .;
        KEEP(*(SORT(.init_array.*)))
        KEEP(*(.init_array))
        __init_array_end = .;
        __fini_array_start = .;
        KEEP(*(SORT(.fini_array.*)))
        KEEP(*(.fini_array))
        __fini_array_end = .;
    } > SSRAM
    .ARM.exidx : { *(.ARM.exidx* .gnu.linkonce.armexidx.*) } > SSRAM
    .data : { . = ALIGN(4); *(.data*) . = ALIGN(4); } > SSRAM
    .bss (NOLOAD) :
    {
        . = ALIGN(4);
        __bss_start__ = .;
        *(.bss*)
        *(COMMON)
        . = ALIGN(4);
        __bss_end__ = .;
    } > SSRAM
    end = .;
    _end = .;
    __end__ = .;
    __stack = ORIGIN(SSRAM) + LENGTH(SSRAM);
    __StackTop = __stack;
}
