/*
 * wnchl firmware harness, Cortex-M side (part of wnchl: c_runtime/cortex_m/wnchl_target.h).
 * Runs on qemu mps2-an386 (M4F) / mps2-an385 (M3, also used for M0+ builds): text via
 * newlib semihosting (rdimon), cost via SysTick on the processor clock. Under
 * `qemu -icount shift=0` SysTick advances with retired instructions, not cycles.
 */
#ifndef WNCHL_TARGET_H
#define WNCHL_TARGET_H

#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <unistd.h>

#define WNCHL_TARGET_FAMILY "cortex_m"
#define WNCHL_STACK_PAINT 0xA5A5A5A5u
#define WNCHL_STACK_WORDS 1024u /* 4 kB painted below main's frame */

#define WNCHL_SYST_CSR (*(volatile uint32_t *)0xE000E010u)
#define WNCHL_SYST_RVR (*(volatile uint32_t *)0xE000E014u)
#define WNCHL_SYST_CVR (*(volatile uint32_t *)0xE000E018u)

static uint32_t wnchl_t0, wnchl_t1;

static inline void wnchl_target_init(void)
{
    WNCHL_SYST_RVR = 0x00FFFFFFu; /* 24-bit down counter, free running */
    WNCHL_SYST_CVR = 0u;
    WNCHL_SYST_CSR = 5u; /* enable, processor clock, no interrupt */
}

static inline void wnchl_putc(char c) { putchar(c); }

static inline void wnchl_tic(void) { wnchl_t0 = WNCHL_SYST_CVR; }

static inline void wnchl_toc(void) { wnchl_t1 = WNCHL_SYST_CVR; }

static __attribute__((unused)) void wnchl_put_ticks(void)
{
    printf("D %lu\n", (unsigned long)((wnchl_t0 - wnchl_t1) & 0x00FFFFFFu));
}

static __attribute__((unused)) uint32_t *wnchl_sp(void)
{
    uint32_t *sp;
    __asm__ volatile("mov %0, sp" : "=r"(sp));
    return sp;
}

/* Stack of the step: before each step 4 kB below the stack pointer are painted, after
 * it the lowest overwritten word is found. The figure counts from main's stack pointer
 * (main's own frame comes from -fstack-usage). */
static unsigned long wnchl_stack_max;
static uint32_t *wnchl_stack_top;

static void __attribute__((noinline, unused)) wnchl_stack_paint(void)
{
    uint32_t *sp = wnchl_sp();
    unsigned int i;
    wnchl_stack_top = sp;
    for (i = 16u; i < WNCHL_STACK_WORDS; ++i) {
        sp[-(int)i] = WNCHL_STACK_PAINT;
    }
}

static __attribute__((unused)) void wnchl_stack_scan(void)
{
    unsigned int i = WNCHL_STACK_WORDS - 1u;
    while (i > 16u && wnchl_stack_top[-(int)i] == WNCHL_STACK_PAINT) {
        --i;
    }
    if (4ul * i > wnchl_stack_max) {
        wnchl_stack_max = 4ul * i;
    }
}

static inline unsigned long wnchl_stack_used(void) { return wnchl_stack_max; }

/* SysTick ticks of a loop of exactly 2 x 100000 instructions: the host converts ticks to
 * instructions with it (qemu's SysTick runs at the board clock, 1 ns = 1 instruction). */
static __attribute__((unused)) void wnchl_calibrate(void)
{
    uint32_t n = 100000u, a, b;
    a = WNCHL_SYST_CVR;
#if defined(__ARM_ARCH_ISA_THUMB) && __ARM_ARCH_ISA_THUMB == 1
    __asm__ volatile("1: sub %0, #1\n bne 1b" : "+l"(n) : : "cc"); /* ARMv6-M, divided syntax */
#else
    __asm__ volatile("1: subs %0, %0, #1\n bne 1b" : "+l"(n) : : "cc");
#endif
    b = WNCHL_SYST_CVR;
    printf("K %lu 200000\n", (unsigned long)((a - b) & 0x00FFFFFFu));
}

/* Live runs: bytes in and out over semihosting (read / write on the host's stdin and
 * stdout through qemu), the step's cost as the SysTick delta (ticks; the calibration
 * says how many ticks 200000 instructions take). */
static inline int wnchl_getc(void)
{
    unsigned char c;
    fflush(stdout);
    return read(0, &c, 1) == 1 ? (int)c : -1;
}

static inline void wnchl_flush(void) { fflush(stdout); }

static __attribute__((unused)) uint32_t wnchl_live_calibration(void)
{
    uint32_t n = 100000u, a, b;
    a = WNCHL_SYST_CVR;
#if defined(__ARM_ARCH_ISA_THUMB) && __ARM_ARCH_ISA_THUMB == 1
    __asm__ volatile("1: sub %0, #1\n bne 1b" : "+l"(n) : : "cc");
#else
    __asm__ volatile("1: subs %0, %0, #1\n bne 1b" : "+l"(n) : : "cc");
#endif
    b = WNCHL_SYST_CVR;
    return (a - b) & 0x00FFFFFFu;
}

static inline void wnchl_live_cost_out(void)
{
    const uint32_t d = (wnchl_t0 - wnchl_t1) & 0x00FFFFFFu;
    fwrite(&d, 4u, 1u, stdout);
}

static inline void wnchl_halt(int code)
{
    fflush(stdout);
    exit(code);
}

#endif /* WNCHL_TARGET_H */
