/*
 * wnchl firmware harness, AVR side (part of wnchl: c_runtime/avr/wnchl_target.h).
 * Talks to the simavr host runner (simavr_run.c) through I/O registers: GPIOR2 = one
 * byte of text, GPIOR1 = timing mark (the runner prints the exact cycle counter).
 * Each is a single OUT instruction, so a mark costs 1 cycle.
 */
#ifndef WNCHL_TARGET_H
#define WNCHL_TARGET_H

#include <avr/interrupt.h>
#include <avr/io.h>
#include <avr/sleep.h>
#include <stdint.h>

#define WNCHL_TARGET_FAMILY "avr"
#define WNCHL_STACK_PAINT 0xA5u

extern uint8_t __heap_start; /* avr-libc: first byte after .bss */

static inline void wnchl_target_init(void) {}

static inline void wnchl_putc(char c) { GPIOR2 = (uint8_t)c; }

static inline void wnchl_tic(void) { GPIOR1 = 1u; }

static inline void wnchl_toc(void) { GPIOR1 = 2u; }

static inline void wnchl_put_ticks(void) {} /* the runner printed both marks */

/* Live runs (simavr_live.c): reading GPIOR0 takes the next byte of the runner's stdin;
 * GPIOR1 = 3 flushes its stdout; the step's cycle count is written by the runner itself
 * at the toc mark, so the firmware sends nothing for it. Cycles are exact: one "tick" of
 * the 200000-instruction calibration loop is one cycle. */
static inline int wnchl_getc(void) { return (int)GPIOR0; }

static inline void wnchl_flush(void) { GPIOR1 = 3u; }

static inline uint32_t wnchl_live_calibration(void) { return 200000ul; }

static inline void wnchl_live_cost_out(void) {}

/* Stack high-water of the step: before each step the free RAM between .bss and the
 * stack pointer is painted, after it the lowest overwritten byte is found; the figure
 * is counted from RAMEND, so it includes main's frame (the whole stack). */
static unsigned long wnchl_stack_max;

static __attribute__((unused)) void wnchl_stack_paint(void)
{
    uint8_t *p = &__heap_start;
    uint8_t *const sp = (uint8_t *)SP;
    while (p + 8 < sp) {
        *p++ = WNCHL_STACK_PAINT;
    }
}

static __attribute__((unused)) void wnchl_stack_scan(void)
{
    const uint8_t *p = &__heap_start;
    unsigned long used;
    while (p <= (const uint8_t *)RAMEND && *p == WNCHL_STACK_PAINT) {
        ++p;
    }
    used = (unsigned long)((const uint8_t *)RAMEND + 1 - p);
    wnchl_stack_max = used > wnchl_stack_max ? used : wnchl_stack_max;
}

static inline unsigned long wnchl_stack_used(void) { return wnchl_stack_max; }

static inline void wnchl_calibrate(void) {} /* simavr counts cycles exactly */

/* simavr stops when the CPU sleeps with interrupts off. */
static inline void wnchl_halt(int code)
{
    (void)code;
    cli();
    sleep_enable();
    for (;;) {
        sleep_cpu();
    }
}

#endif /* WNCHL_TARGET_H */
