/*
 * Start-up code of the replay firmware (no RTOS, no C library start files): the vector table,
 * the reset handler (FPU on, .data copied, .bss cleared, the stack painted, timer 0 started, the
 * semihosting command line split into argv, main called, its status returned to QEMU) and the
 * fault handlers (the fault registers and the stacked PC reported through semihosting, exit 3).
 * Memory layout: mps2.ld.
 */
#include <stdint.h>

#include "platform.h"
#include "semihosting.h"

extern uint32_t __stack_top[], __data_start[], __data_end[], __data_load[], __bss_start[], __bss_end[];
extern int main(int argc, char **argv);

void Reset_Handler(void);
void Fault_Handler(void);
void Default_Handler(void);

#define N_IRQ 32 /* the "num-irq" of QEMU's mps2-an386 / mps2-an500 */

#define IRQ8 Default_Handler, Default_Handler, Default_Handler, Default_Handler, \
             Default_Handler, Default_Handler, Default_Handler, Default_Handler
typedef void (*vector)(void);
__attribute__((section(".vectors"), used)) static const vector vectors[16 + N_IRQ] = {
    (vector)(uintptr_t)__stack_top, /* initial main stack pointer */
    Reset_Handler,
    Default_Handler, /* NMI */
    Fault_Handler,   /* HardFault */
    Fault_Handler,   /* MemManage */
    Fault_Handler,   /* BusFault */
    Fault_Handler,   /* UsageFault */
    0, 0, 0, 0,
    Default_Handler, /* SVCall */
    Default_Handler, /* DebugMonitor */
    0,
    Default_Handler, /* PendSV */
    Default_Handler, /* SysTick */
    IRQ8, IRQ8, IRQ8, IRQ8, /* the N_IRQ external interrupts (none is enabled) */
};

#define SCB_SHCSR (*(volatile uint32_t *)0xE000ED24u)
#define SCB_CFSR (*(volatile uint32_t *)0xE000ED28u)
#define SCB_HFSR (*(volatile uint32_t *)0xE000ED2Cu)
#define SCB_MMFAR (*(volatile uint32_t *)0xE000ED34u)
#define SCB_BFAR (*(volatile uint32_t *)0xE000ED38u)

#define MAX_ARGS 8
static char cmdline[256];
static char *argv_buf[MAX_ARGS + 1];

static void put_hex(char *p, uint32_t v)
{
    int i;
    for (i = 7; i >= 0; --i, v >>= 4) {
        p[i] = "0123456789abcdef"[v & 15u];
    }
}

/* argv from SYS_GET_CMDLINE (QEMU: the arg= items of -semihosting-config, space separated). */
static int split_cmdline(void)
{
    uint32_t block[2] = {(uint32_t)(uintptr_t)cmdline, sizeof cmdline - 1};
    int argc = 0;
    char *p = cmdline;
    if (sh_call(SH_SYS_GET_CMDLINE, block) != 0) {
        return 0;
    }
    cmdline[block[1] < sizeof cmdline ? block[1] : sizeof cmdline - 1] = '\0';
    while (*p != '\0' && argc < MAX_ARGS) {
        while (*p == ' ') {
            *p++ = '\0';
        }
        if (*p == '\0') {
            break;
        }
        argv_buf[argc++] = p;
        while (*p != '\0' && *p != ' ') {
            ++p;
        }
    }
    argv_buf[argc] = 0;
    return argc;
}

/* The C part of the reset: runs with the FPU already enabled (Reset_Handler). */
__attribute__((noreturn, used)) static void reset_c(void)
{
    uint32_t *src = __data_load, *dst = __data_start;
    int argc, status;
    while (dst < __data_end) {
        *dst++ = *src++;
    }
    for (dst = __bss_start; dst < __bss_end; ++dst) {
        *dst = 0u;
    }
    plat_stack_paint();
    SCB_SHCSR |= (1u << 16) | (1u << 17) | (1u << 18); /* MemManage, BusFault, UsageFault enabled */
    PLAT_TIMER0_CTRL = 0u;
    PLAT_TIMER0_RELOAD = 0xFFFFFFFFu;
    PLAT_TIMER0_VALUE = 0xFFFFFFFFu;
    PLAT_TIMER0_CTRL = 1u; /* enabled, PCLK, no interrupt */
    argc = split_cmdline();
    status = main(argc, argv_buf);
    sh_exit((uint32_t)status);
}

/* Coprocessors 10 and 11 (the FPU) to full access before any code may use a floating-point
 * register (hence here, in assembly, before the C part), then the barriers the architecture asks for. */
__attribute__((naked, noreturn)) void Reset_Handler(void)
{
    __asm__ volatile(
        "ldr r0, =0xE000ED88\n"
        "ldr r1, [r0]\n"
        "orr r1, r1, #(0xF << 20)\n"
        "str r1, [r0]\n"
        "dsb\n"
        "isb\n"
        "b reset_c\n");
}

__attribute__((used)) static void fault_report(const uint32_t *frame)
{
    char text[] = "fault: CFSR xxxxxxxx HFSR xxxxxxxx MMFAR xxxxxxxx BFAR xxxxxxxx PC xxxxxxxx\n";
    put_hex(text + 12, SCB_CFSR);
    put_hex(text + 26, SCB_HFSR);
    put_hex(text + 41, SCB_MMFAR);
    put_hex(text + 55, SCB_BFAR);
    put_hex(text + 67, frame[6]);
    sh_call(SH_SYS_WRITE0, text);
    sh_exit(3u);
}

/* The exception frame is on the MSP (no thread stack is ever switched to). */
__attribute__((naked)) void Fault_Handler(void)
{
    __asm__ volatile(
        "mrs r0, msp\n"
        "b fault_report\n");
}

void Default_Handler(void)
{
    sh_call(SH_SYS_WRITE0, "unexpected exception\n");
    sh_exit(4u);
}
