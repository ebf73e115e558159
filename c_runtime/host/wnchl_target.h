/*
 * wnchl firmware harness, host side (part of wnchl: c_runtime/host/wnchl_target.h):
 * the same replay program as on the microcontrollers, built with the host compiler,
 * so target output can be compared with the host's bit for bit. No cost counter.
 */
#ifndef WNCHL_TARGET_H
#define WNCHL_TARGET_H

#include <stdio.h>
#include <stdlib.h>

#define WNCHL_TARGET_FAMILY "host"

static inline void wnchl_target_init(void) {}

static inline void wnchl_putc(char c) { putchar(c); }

static inline void wnchl_tic(void) {}

static inline void wnchl_toc(void) {}

static inline void wnchl_put_ticks(void) {}

static inline void wnchl_stack_paint(void) {}

static inline void wnchl_stack_scan(void) {}

static inline void wnchl_calibrate(void) {}

static inline unsigned long wnchl_stack_used(void) { return 0ul; }

static inline void wnchl_halt(int code)
{
    fflush(stdout);
    exit(code);
}

#endif /* WNCHL_TARGET_H */
