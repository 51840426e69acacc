/*
 * platform.h on the host (compiled with -DPLAT_HOST): stdio files; no counter, no stack or heap
 * measures (0). The host build runs the same replay.c and backends for the bit-for-bit
 * comparison with the target.
 */
#include <stdio.h>

#include "platform.h"

#define MAX_FILES 8
static FILE *files[MAX_FILES];

int plat_open(const char *name, int write)
{
    int h;
    for (h = 0; h < MAX_FILES; ++h) {
        if (files[h] == NULL) {
            files[h] = fopen(name, write ? "wb" : "rb");
            return files[h] == NULL ? -1 : h;
        }
    }
    return -1;
}

long plat_read(int handle, void *buf, long n)
{
    size_t got = fread(buf, 1, (size_t)n, files[handle]);
    return ferror(files[handle]) ? -1 : (long)got;
}

int plat_write(int handle, const void *buf, long n)
{
    return fwrite(buf, 1, (size_t)n, files[handle]) == (size_t)n ? 0 : -1;
}

void plat_close(int handle)
{
    fclose(files[handle]);
    files[handle] = NULL;
}

void plat_message(const char *text)
{
    fputs(text, stderr);
}

uintptr_t plat_stack_top(void) { return 0u; }
void plat_stack_paint(void) {}
uintptr_t plat_stack_lowest(void) { return 0u; }
uint32_t plat_heap_used(void) { return 0u; }
uint32_t plat_stack_size(void) { return 0u; }
