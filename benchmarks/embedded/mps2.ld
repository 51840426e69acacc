/*
 * Linker script of the replay firmware for QEMU's MPS2 boards mps2-an500 (Cortex-M7) and
 * mps2-an386 (Cortex-M4), both as QEMU 7.2 models them (`info mtree`, hw/arm/mps2.c):
 *
 *   0x00000000 .. 0x003fffff  ZBT SSRAM1, 4 MB: the code memory, the vector table at 0 (VTOR
 *                             reset value). It stands in for a flight controller's flash: it
 *                             holds everything read-only (vectors, .text, .rodata with the
 *                             controller tables or DAQP's QP data, .ARM.exidx) and the initial
 *                             values of .data. Nothing writes it at run time.
 *   0x20000000 .. 0x203fffff  ZBT SSRAM2&3, 4 MB: the data memory, the flight controller's SRAM:
 *                             the stack (STACK_SIZE, at the bottom, so that an overflow leaves
 *                             the RAM instead of running into .bss), .data, .bss, then the heap
 *                             (only DAQP's workspaces use it) up to the end.
 *   0x21000000 / 0x60000000   PSRAM, 16 MB (an386 / an500): unused.
 *
 * The same script serves both boards (the two regions are the same on both). A real part is
 * smaller (STM32F765: 2 MB flash, 512 KB SRAM; STM32F405: 1 MB, 192 KB): the sizes the benchmark
 * reports are what has to fit there.
 */
MEMORY
{
    CODE (rx)  : ORIGIN = 0x00000000, LENGTH = 4M
    DATA (rwx) : ORIGIN = 0x20000000, LENGTH = 4M
}

STACK_SIZE = DEFINED(STACK_SIZE) ? STACK_SIZE : 0x8000;

ENTRY(Reset_Handler)

SECTIONS
{
    .vectors :
    {
        KEEP(*(.vectors))
    } > CODE

    .text :
    {
        *(.text .text.*)
        *(.glue_7 .glue_7t .vfp11_veneer .v4_bx)
        KEEP(*(.init))
        KEEP(*(.fini))
    } > CODE

    .rodata :
    {
        . = ALIGN(8);
        *(.rodata .rodata.*)
        . = ALIGN(8);
    } > CODE

    .ARM.exidx :
    {
        __exidx_start = .;
        *(.ARM.exidx* .gnu.linkonce.armexidx.*)
        __exidx_end = .;
    } > CODE

    /* the stack, painted at reset and scanned for its high-water mark (startup.c) */
    .stack (NOLOAD) :
    {
        . = ALIGN(8);
        __stack_limit = .;
        . = . + STACK_SIZE;
        . = ALIGN(8);
        __stack_top = .;
    } > DATA

    .data :
    {
        . = ALIGN(8);
        __data_start = .;
        *(.data .data.*)
        . = ALIGN(8);
        __data_end = .;
    } > DATA AT > CODE
    __data_load = LOADADDR(.data);

    .bss (NOLOAD) :
    {
        . = ALIGN(8);
        __bss_start = .;
        *(.bss .bss.*)
        *(COMMON)
        . = ALIGN(8);
        __bss_end = .;
    } > DATA

    __heap_start = ALIGN(__bss_end, 8);
    __heap_end = ORIGIN(DATA) + LENGTH(DATA);
    end = __heap_start;

    /DISCARD/ : { *(.ARM.attributes.discard) }
}
