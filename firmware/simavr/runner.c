/* The simulated Arduino Mega 2560: the firmware's ELF on libsimavr's ATmega2560, driven over pipes.
 *
 *   abhsmc_simavr FIRMWARE.elf [F_CPU_HZ]
 *
 * Bridges UART0 to the host, emulates the ESP32's I2C slave (address ABHSMC_I2C_ADDRESS), drives the
 * four encoder inputs from wheel speeds the host gives, and times each control step on the step pin
 * (PB7, high while a step runs).  Commands, one per line on stdin:
 *
 *   W <hex>                       bytes for the chip's UART0 receiver (after simavr's first XON, one per
 *                                 byte time of the line)
 *   B <hex>                       as W, each byte received with a framing error (a broken stop bit: noise,
 *                                 or a line held low, which reads as 0x00)
 *   E <right rad/s> <left rad/s> <counts/rev>   wheel speeds seen by the encoders
 *   A <cycle> <right counts> <left counts>      encoder positions to reach at that cycle, at a steady
 *                                 rate (kept after it, as a wheel turns on, until the next command)
 *   F <frames> <max cycles>       run until that many UART blocks came out (or the cycles ran out)
 *   C <cycles>                    run for that many cycles
 *   R <frames> <bytes/s> <seed> <max cycles>   as F, while feeding random bytes at that rate, as fast
 *                                 as the chip's receiver takes them at most (a flood at full baud)
 *   S                             print "S <pc> <sp> <state>" (where the chip is; for debugging)
 *   Q                             quit
 *
 * After F, C and R the runner writes the events of the run, one per line, then a last line:
 *
 *   U <hex>                       a block the chip sent on UART0 (between 0x00 delimiters)
 *   I <hex>                       an I2C write transaction to the slave address
 *   R <cycle>                     a control step starts (the step pin rises)
 *   P <rise cycle> <fall cycle>   a control step (the step pin's pulse)
 *   D <cycle> <ok|timeout|crashed|done> <uart bytes in> <queue>   end of the command
 */
#include <inttypes.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include <simavr/avr_ioport.h>
#include <simavr/avr_twi.h>
#include <simavr/avr_uart.h>
#include <simavr/sim_avr.h>
#include <simavr/sim_elf.h>
#include <simavr/sim_irq.h>

#include "../common/abhsmc_i2c_frame.h"

#define QMAX (1u << 20)
#define ENC_TICK_CYCLES 200u /* encoder update period: 12.5 us at 16 MHz */

static avr_t *avr;
static uint16_t inq[QMAX]; /* a byte, with UART_INPUT_FE if it comes with a framing error */
static size_t inq_head, inq_tail;
static int xon; /* the chip raises XON once its receiver is on: bytes sent before are lost */
static int xon_seen;
/* after the first XON, bytes go in one per byte time of the line: a sender that fills libsimavr 1.6's
 * 64-byte FIFO and waits for XON again was measured waiting 100,000 cycles (a control period) for it */
#define BYTE_US 11.0 /* libsimavr's byte time at 1 Mbaud (it counts 11 bits) */
static avr_cycle_count_t byte_cycles;
static avr_irq_t *uart_in;
static uint64_t uart_bytes_in;

/* output events */
static uint8_t blk[4096];
static size_t blk_len;
static unsigned blocks_out;
static uint8_t i2c_buf[512];
static size_t i2c_len;
static int i2c_selected;
static avr_irq_t *i2c_irqs;
static avr_cycle_count_t pin_rise;

/* encoders */
static double enc_pos[2];   /* counts (fractional) [right, left] */
static double enc_rate[2];  /* counts per cycle */
static long enc_shown[2];
static avr_irq_t *enc_pins[2][2];

/* flood */
static double flood_rate; /* bytes per cycle */
static double flood_acc;
static uint64_t flood_rng;

static void hexline(char tag, const uint8_t *b, size_t n)
{
    putchar(tag);
    putchar(' ');
    for (size_t i = 0; i < n; i++)
        printf("%02x", b[i]);
    putchar('\n');
}

static void uart_out_hook(struct avr_irq_t *irq, uint32_t value, void *param)
{
    (void)irq; (void)param;
    uint8_t b = (uint8_t)value;
    if (b == 0) {
        if (blk_len) {
            hexline('U', blk, blk_len);
            blocks_out++;
        }
        blk_len = 0;
    } else if (blk_len < sizeof(blk)) {
        blk[blk_len++] = b;
    }
}

static void xon_hook(struct avr_irq_t *irq, uint32_t value, void *param) { (void)irq; (void)value; (void)param; xon = 1; xon_seen = 1; }
static void xoff_hook(struct avr_irq_t *irq, uint32_t value, void *param) { (void)irq; (void)value; (void)param; xon = 0; }

static avr_cycle_count_t feed_tick(struct avr_t *a, avr_cycle_count_t when, void *param)
{
    (void)a; (void)param;
    if (xon_seen && inq_head != inq_tail) {
        uint16_t b = inq[inq_tail];
        inq_tail = (inq_tail + 1) % QMAX;
        uart_bytes_in++;
        avr_raise_irq(uart_in, b);
    }
    return when + byte_cycles;
}

static void push_byte(uint16_t b)
{
    size_t nx = (inq_head + 1) % QMAX;
    if (nx != inq_tail) {
        inq[inq_head] = b;
        inq_head = nx;
    }
}

static void step_pin_hook(struct avr_irq_t *irq, uint32_t value, void *param)
{
    (void)irq; (void)param;
    if (value) {
        pin_rise = avr->cycle;
        printf("R %" PRIu64 "\n", (uint64_t)pin_rise);
    }
    else if (pin_rise)
        printf("P %" PRIu64 " %" PRIu64 "\n", (uint64_t)pin_rise, (uint64_t)avr->cycle);
}

static void i2c_flush(void)
{
    if (i2c_selected && i2c_len)
        hexline('I', i2c_buf, i2c_len);
    i2c_len = 0;
}

/* the ESP32 as simavr sees it: acknowledges its address and every byte written to it */
static void i2c_hook(struct avr_irq_t *irq, uint32_t value, void *param)
{
    (void)irq; (void)param;
    avr_twi_msg_irq_t v;
    v.u.v = value;
    if (v.u.twi.msg & TWI_COND_STOP) {
        i2c_flush();
        i2c_selected = 0;
    }
    if (v.u.twi.msg & TWI_COND_START) {
        i2c_flush();
        i2c_selected = 0;
        if ((v.u.twi.addr >> 1) == ABHSMC_I2C_ADDRESS && !(v.u.twi.addr & 1)) {
            i2c_selected = v.u.twi.addr;
            avr_raise_irq(i2c_irqs + TWI_IRQ_INPUT, avr_twi_irq_msg(TWI_COND_ACK, (uint8_t)i2c_selected, 1));
        }
    }
    if (i2c_selected && (v.u.twi.msg & TWI_COND_WRITE)) {
        avr_raise_irq(i2c_irqs + TWI_IRQ_INPUT, avr_twi_irq_msg(TWI_COND_ACK, (uint8_t)i2c_selected, 1));
        if (i2c_len < sizeof(i2c_buf))
            i2c_buf[i2c_len++] = v.u.twi.data;
    }
}

static const uint8_t GRAY[4] = {0, 1, 3, 2}; /* AB (A = bit 0) of count mod 4: the firmware counts up */

static avr_cycle_count_t enc_tick(struct avr_t *a, avr_cycle_count_t when, void *param)
{
    (void)param;
    (void)a;
    for (int w = 0; w < 2; w++) {
        enc_pos[w] += enc_rate[w] * ENC_TICK_CYCLES;
        long c = (long)floor(enc_pos[w]);
        if (c != enc_shown[w]) {
            /* one quadrature step per tick at most (12.5 us; 40,000 counts/s) */
            enc_shown[w] += c > enc_shown[w] ? 1 : -1;
            uint8_t ab = GRAY[((enc_shown[w] % 4) + 4) % 4];
            avr_raise_irq(enc_pins[w][0], ab & 1u);
            avr_raise_irq(enc_pins[w][1], (ab >> 1) & 1u);
        }
    }
    return when + ENC_TICK_CYCLES;
}

static avr_cycle_count_t flood_tick(struct avr_t *a, avr_cycle_count_t when, void *param)
{
    (void)a; (void)param;
    if (flood_rate > 0) {
        flood_acc += flood_rate * 100.0;
        /* at most a few bytes wait: the receiver is kept busy, never buried (simavr paces its UART) */
        while (flood_acc >= 1.0 && (inq_head + QMAX - inq_tail) % QMAX < 8) {
            flood_rng ^= flood_rng << 13;
            flood_rng ^= flood_rng >> 7;
            flood_rng ^= flood_rng << 17;
            push_byte((uint8_t)(flood_rng >> 24));
            flood_acc -= 1.0;
        }
        if (flood_acc > 8.0)
            flood_acc = 8.0;
    }
    return when + 100;
}

static const char *run_until(unsigned frames, uint64_t max_cycles)
{
    avr_cycle_count_t end = avr->cycle + max_cycles;
    unsigned start = blocks_out;
    while (avr->cycle < end) {
        if (frames && blocks_out - start >= frames)
            return "ok";
        int st = avr_run(avr);
        if (st == cpu_Crashed)
            return "crashed";
        if (st == cpu_Done)
            return "done";
    }
    return frames ? "timeout" : "ok";
}

/* libsimavr's default sleep waits in real time for the cycles the chip sleeps: run as fast as we can */
static void no_wait(avr_t *a, avr_cycle_count_t how_long) { (void)a; (void)how_long; }

static int unhex(int c) { return c <= '9' ? c - '0' : (c | 0x20) - 'a' + 10; }

int main(int argc, char **argv)
{
    if (argc < 2) {
        fprintf(stderr, "usage: %s FIRMWARE.elf [F_CPU_HZ]\n", argv[0]);
        return 2;
    }
    /* libsimavr reports the loaded sections on stdout: keep that channel for the events */
    fflush(stdout);
    int out_fd = dup(1);
    dup2(2, 1);
    elf_firmware_t fw;
    memset(&fw, 0, sizeof(fw));
    if (elf_read_firmware(argv[1], &fw) != 0) {
        fprintf(stderr, "abhsmc_simavr: cannot read the firmware %s (an AVR ELF file)\n", argv[1]);
        return 2;
    }
    avr = avr_make_mcu_by_name("atmega2560");
    if (!avr) {
        fprintf(stderr, "abhsmc_simavr: this libsimavr has no atmega2560 core\n");
        return 2;
    }
    avr_init(avr);
    avr->log = LOG_ERROR;
    avr->sleep = no_wait;
    avr_load_firmware(avr, &fw);
    fflush(stdout);
    dup2(out_fd, 1);
    close(out_fd);
    avr->frequency = argc > 2 ? (uint32_t)strtoul(argv[2], NULL, 10) : 16000000u;

    uint32_t flags = 0;
    avr_ioctl(avr, AVR_IOCTL_UART_GET_FLAGS('0'), &flags);
    flags &= ~(uint32_t)(AVR_UART_FLAG_STDIO | AVR_UART_FLAG_POLL_SLEEP);
    avr_ioctl(avr, AVR_IOCTL_UART_SET_FLAGS('0'), &flags);
    uart_in = avr_io_getirq(avr, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_INPUT);
    avr_irq_register_notify(avr_io_getirq(avr, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_OUTPUT), uart_out_hook, NULL);
    avr_irq_register_notify(avr_io_getirq(avr, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_OUT_XON), xon_hook, NULL);
    avr_irq_register_notify(avr_io_getirq(avr, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_OUT_XOFF), xoff_hook, NULL);

    avr_irq_register_notify(avr_io_getirq(avr, AVR_IOCTL_IOPORT_GETIRQ('B'), 7), step_pin_hook, NULL);

    static const char *names[] = {"=twi.slave.in", "=twi.slave.out"};
    i2c_irqs = avr_alloc_irq(&avr->irq_pool, 0, 2, names);
    avr_irq_register_notify(i2c_irqs + TWI_IRQ_OUTPUT, i2c_hook, NULL);
    avr_connect_irq(i2c_irqs + TWI_IRQ_INPUT, avr_io_getirq(avr, AVR_IOCTL_TWI_GETIRQ(0), TWI_IRQ_INPUT));
    avr_connect_irq(avr_io_getirq(avr, AVR_IOCTL_TWI_GETIRQ(0), TWI_IRQ_OUTPUT), i2c_irqs + TWI_IRQ_OUTPUT);

    enc_pins[0][0] = avr_io_getirq(avr, AVR_IOCTL_IOPORT_GETIRQ('E'), 4);
    enc_pins[0][1] = avr_io_getirq(avr, AVR_IOCTL_IOPORT_GETIRQ('E'), 5);
    enc_pins[1][0] = avr_io_getirq(avr, AVR_IOCTL_IOPORT_GETIRQ('D'), 2);
    enc_pins[1][1] = avr_io_getirq(avr, AVR_IOCTL_IOPORT_GETIRQ('D'), 3);
    for (int w = 0; w < 2; w++)
        for (int k = 0; k < 2; k++)
            avr_raise_irq(enc_pins[w][k], 0);
    avr_cycle_timer_register(avr, ENC_TICK_CYCLES, enc_tick, NULL);
    avr_cycle_timer_register(avr, 100, flood_tick, NULL);
    byte_cycles = (avr_cycle_count_t)(BYTE_US * 1e-6 * avr->frequency + 0.5);
    avr_cycle_timer_register(avr, byte_cycles, feed_tick, NULL);

    static char line[1 << 16];
    setvbuf(stdout, NULL, _IOFBF, 1 << 16);
    while (fgets(line, sizeof(line), stdin)) {
        const char *res = NULL;
        unsigned frames = 0;
        unsigned long long cyc = 0;
        switch (line[0]) {
        case 'W':
        case 'B': {
            uint16_t flag = line[0] == 'B' ? UART_INPUT_FE : 0;
            for (char *p = line + 2; p[0] && p[1] && p[0] != '\n'; p += 2)
                push_byte((uint16_t)(unhex(p[0]) << 4 | unhex(p[1]) | flag));
            continue;
        }
        case 'E': {
            double wr, wl, cpr;
            if (sscanf(line + 1, "%lf %lf %lf", &wr, &wl, &cpr) == 3) {
                enc_rate[0] = wr * cpr / (2.0 * M_PI) / avr->frequency;
                enc_rate[1] = wl * cpr / (2.0 * M_PI) / avr->frequency;
            }
            continue;
        }
        case 'A': {
            unsigned long long at;
            double pr, pl;
            if (sscanf(line + 1, "%llu %lf %lf", &at, &pr, &pl) == 3 && at > avr->cycle + ENC_TICK_CYCLES) {
                double span = (double)(at - avr->cycle);
                for (int w = 0; w < 2; w++) {
                    double rate = ((w ? pl : pr) - enc_pos[w]) / span;
                    /* the emitter moves one count per tick at most: a faster rate would only run away */
                    double top = 1.0 / ENC_TICK_CYCLES;
                    enc_rate[w] = rate > top ? top : (rate < -top ? -top : rate);
                }
            }
            continue;
        }
        case 'F':
            if (sscanf(line + 1, "%u %llu", &frames, &cyc) == 2)
                res = run_until(frames, cyc);
            break;
        case 'C':
            if (sscanf(line + 1, "%llu", &cyc) == 1)
                res = run_until(0, cyc);
            break;
        case 'R': {
            double rate;
            unsigned long long seed;
            if (sscanf(line + 1, "%u %lf %llu %llu", &frames, &rate, &seed, &cyc) == 4) {
                flood_rate = rate / avr->frequency;
                flood_rng = seed * 2654435761ull + 1;
                res = run_until(frames, cyc);
                flood_rate = 0;
            }
            break;
        }
        case 'Q':
            fflush(stdout);
            return 0;
        case 'S': /* where the chip is: program counter (byte address), stack pointer, state */
            printf("S %x %x %d %g %g %g %g %ld %ld\n", (unsigned)avr->pc, (unsigned)(avr->data[0x5d] | (avr->data[0x5e] << 8)), avr->state, enc_rate[0] * avr->frequency, enc_rate[1] * avr->frequency, enc_pos[0], enc_pos[1], enc_shown[0], enc_shown[1]);
            fflush(stdout);
            continue;
        default:
            break;
        }
        if (!res)
            res = "bad-command";
        printf("D %" PRIu64 " %s %" PRIu64 " %zu\n", (uint64_t)avr->cycle, res, uart_bytes_in,
               (inq_head + QMAX - inq_tail) % QMAX);
        fflush(stdout);
    }
    return 0;
}
