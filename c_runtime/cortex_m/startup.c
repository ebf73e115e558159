/*
 * Minimal Cortex-M start-up for wnchl firmware (part of wnchl: c_runtime/cortex_m/startup.c).
 * Vector table (initial SP, reset, faults), FPU enable on M4F, then newlib's _start
 * (zeroes .bss, sets up semihosting stdio with rdimon, calls main, exit).
 */
#include <stdint.h>

extern uint32_t __stack;
extern void _start(void);

void Reset_Handler(void);
void Fault_Handler(void);

void Reset_Handler(void)
{
#if defined(__ARM_FP)
    /* CPACR: full access to CP10 / CP11, before any floating-point instruction. */
    *(volatile uint32_t *)0xE000ED88u |= 0xFu << 20;
    __asm__ volatile("dsb\n isb");
#endif
    _start();
    for (;;) {
    }
}

void Fault_Handler(void)
{
    for (;;) {
    }
}

__attribute__((section(".vectors"), used)) static void (*const vectors[16])(void) = {
    (void (*)(void))(&__stack), Reset_Handler, Fault_Handler, Fault_Handler,
    Fault_Handler, Fault_Handler, Fault_Handler, 0, 0, 0, 0,
    Fault_Handler, Fault_Handler, 0, Fault_Handler, Fault_Handler,
};
