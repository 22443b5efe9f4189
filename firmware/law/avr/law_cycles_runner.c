/* Runs an AVR ELF under simavr and reports the cycles between its PORTB markers.
 *
 * Usage: law_cycles_runner FIRMWARE.elf
 * The firmware writes PORTB = 1 before and PORTB = 2 after each measured section; the runner reads the
 * simulator's cycle counter (avr->cycle) at those writes. Output: one line "C <cycles>" per section, then
 * everything the firmware printed on UART0, then "F <f_cpu_hz>" and "T <total cycles>".
 */
#include <simavr/avr_ioport.h>
#include <simavr/avr_uart.h>
#include <simavr/sim_avr.h>
#include <simavr/sim_elf.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

static uint64_t t_start;
static char uart_buf[1 << 20];
static size_t uart_len;

static void port_cb(struct avr_irq_t *irq, uint32_t value, void *param)
{
    avr_t *avr = (avr_t *)param;
    (void)irq;
    if (value == 1) t_start = avr->cycle;
    else if (value == 2) printf("C %llu\n", (unsigned long long)(avr->cycle - t_start));
}

static void uart_cb(struct avr_irq_t *irq, uint32_t value, void *param)
{
    (void)irq;
    (void)param;
    if (uart_len < sizeof uart_buf) uart_buf[uart_len++] = (char)value;
}

int main(int argc, char **argv)
{
    elf_firmware_t fw;
    avr_t *avr;
    uint32_t flags = 0;
    int state = cpu_Running;
    if (argc != 2) {
        fprintf(stderr, "usage: %s FIRMWARE.elf\n", argv[0]);
        return 2;
    }
    memset(&fw, 0, sizeof fw);
    if (elf_read_firmware(argv[1], &fw) != 0) {
        fprintf(stderr, "cannot read the firmware %s\n", argv[1]);
        return 2;
    }
    avr = avr_make_mcu_by_name(fw.mmcu[0] ? fw.mmcu : "atmega2560");
    if (!avr) {
        fprintf(stderr, "simavr does not know the MCU '%s'\n", fw.mmcu);
        return 2;
    }
    avr_init(avr);
    avr_load_firmware(avr, &fw);
    if (!avr->frequency) avr->frequency = 16000000;
    avr_irq_register_notify(avr_io_getirq(avr, AVR_IOCTL_IOPORT_GETIRQ('B'), IOPORT_IRQ_REG_PORT), port_cb, avr);
    avr_irq_register_notify(avr_io_getirq(avr, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_OUTPUT), uart_cb, NULL);
    avr_ioctl(avr, AVR_IOCTL_UART_GET_FLAGS('0'), &flags);
    flags &= ~(AVR_UART_FLAG_STDIO | AVR_UART_FLAG_POLL_SLEEP); /* no console echo; no real-time sleep while the firmware polls the UART status */
    avr_ioctl(avr, AVR_IOCTL_UART_SET_FLAGS('0'), &flags);
    while (state != cpu_Done && state != cpu_Crashed) state = avr_run(avr);
    fwrite(uart_buf, 1, uart_len, stdout);
    printf("F %u\nT %llu\n", (unsigned)avr->frequency, (unsigned long long)avr->cycle);
    return state == cpu_Crashed ? 1 : 0;
}
