/*
 * platform.h on the bare-metal MPS2 target: semihosting files, the painted stack, the heap
 * (newlib's malloc, used by DAQP's set-up only, grows through _sbrk from the end of .bss) and
 * the few system calls newlib may reference (none of them does anything useful here).
 */
#include <errno.h>
#include <stdint.h>
#include <string.h>

#include "platform.h"
#include "semihosting.h"

#define STACK_PATTERN 0xA5C3E1F0u

extern uint32_t __stack_limit[], __stack_top[];
extern char __heap_start[], __heap_end[];

int plat_open(const char *name, int write)
{
    uint32_t block[3] = {(uint32_t)(uintptr_t)name, write ? SH_MODE_WB : SH_MODE_RB, (uint32_t)strlen(name)};
    return (int)sh_call(SH_SYS_OPEN, block);
}

long plat_read(int handle, void *buf, long n)
{
    uint32_t block[3] = {(uint32_t)handle, (uint32_t)(uintptr_t)buf, (uint32_t)n};
    uint32_t left = sh_call(SH_SYS_READ, block); /* bytes NOT read */
    return left > (uint32_t)n ? -1 : n - (long)left;
}

int plat_write(int handle, const void *buf, long n)
{
    uint32_t block[3] = {(uint32_t)handle, (uint32_t)(uintptr_t)buf, (uint32_t)n};
    return sh_call(SH_SYS_WRITE, block) == 0 ? 0 : -1; /* bytes NOT written */
}

void plat_close(int handle)
{
    uint32_t block[1] = {(uint32_t)handle};
    sh_call(SH_SYS_CLOSE, block);
}

void plat_message(const char *text)
{
    sh_call(SH_SYS_WRITE0, text);
}

/* Paint [__stack_limit, sp) (the caller's frame and above untouched). Volatile stores: the
 * compiler must not turn the loop into a call of memset, whose frame would lie in the region. */
__attribute__((noinline)) void plat_stack_paint(void)
{
    volatile uint32_t *p = __stack_limit;
    uint32_t *sp = (uint32_t *)plat_sp();
    while (p < (volatile uint32_t *)sp) {
        *p++ = STACK_PATTERN;
    }
}

uintptr_t plat_stack_lowest(void)
{
    const volatile uint32_t *p = __stack_limit;
    while (p < (volatile uint32_t *)__stack_top && *p == STACK_PATTERN) {
        ++p;
    }
    return (uintptr_t)p;
}

uintptr_t plat_stack_top(void)
{
    return (uintptr_t)__stack_top;
}

uint32_t plat_stack_size(void)
{
    return (uint32_t)((uintptr_t)__stack_top - (uintptr_t)__stack_limit);
}

static char *heap_end = __heap_start;

uint32_t plat_heap_used(void)
{
    return (uint32_t)(heap_end - __heap_start);
}

/* newlib's system calls: the heap, and failing stubs for what malloc's code may reference. */
void *_sbrk(ptrdiff_t incr)
{
    char *old = heap_end;
    if (incr < 0 || incr > __heap_end - heap_end) {
        errno = ENOMEM;
        return (void *)-1;
    }
    heap_end += incr;
    return old;
}

void _exit(int status)
{
    sh_exit((uint32_t)status);
}

int _kill(int pid, int sig)
{
    (void)pid;
    (void)sig;
    errno = EINVAL;
    return -1;
}

int _getpid(void)
{
    return 1;
}
