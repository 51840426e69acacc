/*
 * ARM semihosting (the "Semihosting for AArch32 and AArch64" specification, version 2): the
 * target executes BKPT 0xAB with the operation in r0 and a pointer to its argument block in r1;
 * the debugger (here QEMU, -semihosting-config enable=on,target=native) performs it on the host
 * and returns the result in r0. Only the operations the replay firmware uses.
 */
#ifndef EMBEDDED_SEMIHOSTING_H
#define EMBEDDED_SEMIHOSTING_H

#include <stdint.h>

#define SH_SYS_OPEN 0x01u
#define SH_SYS_CLOSE 0x02u
#define SH_SYS_WRITE0 0x04u
#define SH_SYS_WRITE 0x05u
#define SH_SYS_READ 0x06u
#define SH_SYS_GET_CMDLINE 0x15u
#define SH_SYS_EXIT_EXTENDED 0x20u

#define SH_MODE_RB 1u /* fopen mode indices of SYS_OPEN */
#define SH_MODE_WB 5u
#define SH_ADP_STOPPED_APPLICATION_EXIT 0x20026u

static inline uint32_t sh_call(uint32_t op, const void *arg)
{
    register uint32_t r0 __asm__("r0") = op;
    register const void *r1 __asm__("r1") = arg;
    __asm__ volatile("bkpt 0xab" : "+r"(r0) : "r"(r1) : "memory");
    return r0;
}

/* Stop the emulation with an exit status (QEMU exits with it). */
__attribute__((noreturn)) static inline void sh_exit(uint32_t status)
{
    const uint32_t block[2] = {SH_ADP_STOPPED_APPLICATION_EXIT, status};
    sh_call(SH_SYS_EXIT_EXTENDED, block);
    for (;;) {
    }
}

#endif /* EMBEDDED_SEMIHOSTING_H */
