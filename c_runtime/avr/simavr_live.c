/*
 * Live runner for wnchl's AVR firmware (part of wnchl: c_runtime/avr/simavr_live.c).
 * Links against libsimavr. Usage: simavr_live MCU FREQ_HZ FIRMWARE.elf
 *
 * The firmware runs inside the Python simulator loop, one control step at a time:
 * every read of GPIOR0 by the firmware takes the next byte of stdin (blocking; the
 * observations and commands from Python), every byte written to GPIOR2 goes to stdout
 * (the actions), a write of 2 to GPIOR1 (the end of a step's timing) emits the step's
 * exact cycle count as 4 little-endian bytes, a write of 3 flushes stdout. A write of 1
 * to GPIOR1 starts the timing. End of stdin stops the simulation. Exit codes: 0 done,
 * 3 crashed, 2 usage / load errors.
 */
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include <simavr/sim_avr.h>
#include <simavr/sim_elf.h>
#include <simavr/sim_io.h>

#define IO_GPIOR0 (0x1E + 0x20) /* data-space addresses, same on ATmega328P and 2560 */
#define IO_GPIOR1 (0x2A + 0x20)
#define IO_GPIOR2 (0x2B + 0x20)

static uint64_t tic_cycle;
static int stdin_done;
static FILE *channel; /* the original stdout; fd 1 goes to stderr (simavr's own messages) */

static uint8_t on_input(avr_t *avr, avr_io_addr_t addr, void *param)
{
    int c;
    (void)addr; (void)param;
    c = getchar();
    if (c == EOF) {
        stdin_done = 1;
        avr->state = cpu_Done;
        return 0;
    }
    return (uint8_t)c;
}

static void on_text(avr_t *avr, avr_io_addr_t addr, uint8_t v, void *param)
{
    (void)avr; (void)addr; (void)param;
    fputc((int)v, channel);
}

static void on_mark(avr_t *avr, avr_io_addr_t addr, uint8_t v, void *param)
{
    (void)addr; (void)param;
    if (v == 1u) {
        tic_cycle = avr->cycle;
    } else if (v == 2u) {
        const uint64_t d = avr->cycle - tic_cycle;
        const uint32_t c = d > 0xFFFFFFFFull ? 0xFFFFFFFFu : (uint32_t)d;
        fputc((int)(c & 0xFFu), channel);
        fputc((int)((c >> 8) & 0xFFu), channel);
        fputc((int)((c >> 16) & 0xFFu), channel);
        fputc((int)((c >> 24) & 0xFFu), channel);
    } else if (v == 3u) {
        fflush(channel);
    }
}

int main(int argc, char **argv)
{
    elf_firmware_t fw;
    avr_t *avr;
    int state;
    if (argc != 4) {
        fprintf(stderr, "usage: %s MCU FREQ_HZ FIRMWARE.elf\n", argv[0]);
        return 2;
    }
    fflush(stdout);
    channel = fdopen(dup(1), "wb");
    if (channel == NULL || dup2(2, 1) < 0) {
        fprintf(stderr, "cannot set up the output channel\n");
        return 2;
    }
    memset(&fw, 0, sizeof fw);
    if (elf_read_firmware(argv[3], &fw) != 0) {
        fprintf(stderr, "cannot read %s\n", argv[3]);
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
    avr_load_firmware(avr, &fw);
    avr_register_io_read(avr, IO_GPIOR0, on_input, NULL);
    avr_register_io_write(avr, IO_GPIOR1, on_mark, NULL);
    avr_register_io_write(avr, IO_GPIOR2, on_text, NULL);
    do {
        state = avr_run(avr);
    } while (state != cpu_Done && state != cpu_Crashed && !stdin_done);
    fflush(channel);
    if (state == cpu_Crashed) {
        fprintf(stderr, "AVR crashed at cycle %llu\n", (unsigned long long)avr->cycle);
        return 3;
    }
    return 0;
}
