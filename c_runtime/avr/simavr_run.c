/*
 * Host runner for wnchl's AVR firmware (part of wnchl: c_runtime/avr/simavr_run.c).
 * Links against libsimavr. Usage: simavr_run MCU FREQ_HZ MAX_CYCLES FIRMWARE.elf
 *
 * The firmware talks through two general-purpose I/O registers, each an OUT instruction
 * (1 cycle): a byte written to GPIOR2 is text and goes to stdout; a write to GPIOR1 is a
 * timing mark, printed as "T <cycle>" with simavr's exact cycle counter. The firmware
 * stops with cli + sleep, which simavr reports as cpu_Done. Exit codes: 0 done,
 * 3 crashed, 4 over MAX_CYCLES, 2 usage / load errors.
 */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include <simavr/sim_avr.h>
#include <simavr/sim_elf.h>
#include <simavr/sim_io.h>

#define IO_GPIOR1 (0x2A + 0x20) /* data-space addresses, same on ATmega328P and 2560 */
#define IO_GPIOR2 (0x2B + 0x20)

static void on_text(avr_t *avr, avr_io_addr_t addr, uint8_t v, void *param)
{
    (void)avr; (void)addr; (void)param;
    putchar((int)v);
}

static void on_mark(avr_t *avr, avr_io_addr_t addr, uint8_t v, void *param)
{
    (void)addr; (void)v; (void)param;
    printf("T %llu\n", (unsigned long long)avr->cycle);
}

int main(int argc, char **argv)
{
    elf_firmware_t fw;
    avr_t *avr;
    unsigned long long max_cycles;
    int state;
    if (argc != 5) {
        fprintf(stderr, "usage: %s MCU FREQ_HZ MAX_CYCLES FIRMWARE.elf\n", argv[0]);
        return 2;
    }
    memset(&fw, 0, sizeof fw);
    if (elf_read_firmware(argv[4], &fw) != 0) {
        fprintf(stderr, "cannot read %s\n", argv[4]);
        return 2;
    }
    avr = avr_make_mcu_by_name(argv[1]);
    if (!avr) {
        fprintf(stderr, "simavr does not know mcu %s\n", argv[1]);
        return 2;
    }
    avr_init(avr);
    avr->log = LOG_ERROR;
    avr->frequency = (uint32_t)strtoul(argv[2], NULL, 10);
    max_cycles = strtoull(argv[3], NULL, 10);
    avr_load_firmware(avr, &fw);
    avr_register_io_write(avr, IO_GPIOR1, on_mark, NULL);
    avr_register_io_write(avr, IO_GPIOR2, on_text, NULL);
    do {
        state = avr_run(avr);
        if (avr->cycle > max_cycles) {
            fflush(stdout);
            fprintf(stderr, "firmware still running after %llu cycles\n", max_cycles);
            return 4;
        }
    } while (state != cpu_Done && state != cpu_Crashed);
    fflush(stdout);
    if (state == cpu_Crashed) {
        fprintf(stderr, "AVR crashed at cycle %llu\n", (unsigned long long)avr->cycle);
        return 3;
    }
    printf("DONE %llu\n", (unsigned long long)avr->cycle);
    return 0;
}
