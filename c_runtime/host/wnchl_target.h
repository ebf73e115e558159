/*
 * wnchl firmware harness, host side (part of wnchl: c_runtime/host/wnchl_target.h):
 * the same replay program as on the microcontrollers, built with the host compiler,
 * so target output can be compared with the host's bit for bit. No cost counter.
 */
#ifndef WNCHL_TARGET_H
#define WNCHL_TARGET_H

#include <stdint.h>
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

/* Live runs: bytes over stdio; no cost counter (the cost is sent as 0). */
static inline int wnchl_getc(void)
{
    fflush(stdout);
    return getchar();
}

static inline void wnchl_flush(void) { fflush(stdout); }

static inline uint32_t wnchl_live_calibration(void) { return 200000u; }

static inline void wnchl_live_cost_out(void)
{
    const unsigned char zero[4] = {0u, 0u, 0u, 0u};
    fwrite(zero, 1u, 4u, stdout);
}

static inline void wnchl_halt(int code)
{
    fflush(stdout);
    exit(code);
}

#endif /* WNCHL_TARGET_H */
