/*
 * What the replay (replay.c) needs from the machine it runs on: files, an instruction counter,
 * the stack pointer and its high-water mark. Two implementations:
 *
 *   platform_mps2.c  the bare-metal target (QEMU mps2-an500 / mps2-an386): files through ARM
 *                    semihosting, the counter from the board's CMSDK APB timer 0 (under
 *                    `qemu-system-arm -icount shift=S` the virtual clock advances 2^S ns per
 *                    instruction and the timer counts that clock at 25 MHz), the stack painted
 *                    with STACK_PATTERN and scanned;
 *   platform_host.c  the host build (gcc, Linux): stdio files, the counter and the stack
 *                    measures 0 (only the results are compared).
 */
#ifndef EMBEDDED_PLATFORM_H
#define EMBEDDED_PLATFORM_H

#include <stddef.h>
#include <stdint.h>

/* Open a file for reading (write == 0) or writing (binary, truncated): a handle >= 0, or -1. */
int plat_open(const char *name, int write);
/* Read up to n bytes: the number read (0 at the end of the file), or -1. */
long plat_read(int handle, void *buf, long n);
/* Write n bytes: 0, or -1 when not all were written. */
int plat_write(int handle, const void *buf, long n);
void plat_close(int handle);
/* A message for the person running it (semihosting console / stderr). */
void plat_message(const char *text);

/* One past the highest stack address (the initial stack pointer; 0 on the host). */
uintptr_t plat_stack_top(void);
/* Paint the stack below the caller with the pattern (no-op on the host). */
void plat_stack_paint(void);
/* The lowest stack address written since the last paint (0 on the host). */
uintptr_t plat_stack_lowest(void);
/* Heap bytes handed out by sbrk (malloc's arena; 0 on the host). */
uint32_t plat_heap_used(void);
/* Size of the stack region in bytes (0 on the host). */
uint32_t plat_stack_size(void);

#ifdef PLAT_HOST
static inline uint32_t plat_counter(void) { return 0u; }
static inline uintptr_t plat_sp(void) { return 0u; }
static inline void plat_counter_restart(void) {}
#else
/* CMSDK APB timer 0 of the MPS2 boards (25 MHz PCLK in QEMU): CTRL, VALUE (down-counter), RELOAD. */
#define PLAT_TIMER0_CTRL (*(volatile uint32_t *)0x40000000u)
#define PLAT_TIMER0_VALUE (*(volatile uint32_t *)0x40000004u)
#define PLAT_TIMER0_RELOAD (*(volatile uint32_t *)0x40000008u)
/* Timer ticks elapsed since the last restart (an up-count; one load of the timer register). */
static inline uint32_t plat_counter(void) { return 0xFFFFFFFFu - PLAT_TIMER0_VALUE; }
/* Set the count back to 0 (outside the brackets: a bracket never spans a wrap). */
static inline void plat_counter_restart(void) { PLAT_TIMER0_VALUE = 0xFFFFFFFFu; }
static inline uintptr_t plat_sp(void)
{
    uintptr_t sp;
    __asm__ volatile("mov %0, sp" : "=r"(sp));
    return sp;
}
#endif

#endif /* EMBEDDED_PLATFORM_H */
