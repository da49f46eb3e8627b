/* pneugen rig firmware: the hardware abstraction.
 *
 * Two implementations, one interface: hal_stm32f4.c (the STM32F405/F407 registers: ADC, GPIO,
 * TIM2, USART1, IWDG; the real board) and hal_pil.c (processor-in-the-loop under QEMU's
 * netduinoplus2: samples and replies over semihosting named pipes, lock-step with the host's
 * plant). Everything above this file (main.c, app.c, the C API, the generated code) is the same
 * source in both builds. */
#ifndef PNEUGEN_HAL_H
#define PNEUGEN_HAL_H

#include <stdint.h>

/* what the application reports once per loop iteration (telemetry; the PIL reply) */
#include "pneugen_pil_protocol.h" /* hal_report_t: the REPORT frame */

void hal_init(void);
/* Block until the next sample instant. Returns 0, or 1 when the loop must stop (PIL: the host
 * ended the run). */
int hal_wait_sample(void);
int32_t hal_read_lvdt(void);      /* LVDT ADC counts, 0 .. 2^PNEUGEN_LVDT_BITS - 1 */
int32_t hal_read_pressure(void);  /* pressure ADC counts, 0 .. 2^PNEUGEN_PRESSURE_BITS - 1 */
/* The estimator's channel, in LVDT counts. On the rig it is the sprung mass's LVDT (the last
 * hal_read_lvdt), or with [sensors] base_lvdt the actuator's LVDT on PA2 (the base motion); in
 * PIL the host feeds the scenario's measured channel. */
int32_t hal_read_measured(void);
void hal_set_valves(uint32_t mask);
/* A free-running counter for the iteration's length, and whether the iteration that started at
 * `start` missed its deadline (the next sample instant came before it ended). */
uint32_t hal_counter(void);
int hal_deadline_missed(uint32_t start);
void hal_report(const hal_report_t *r);
/* Independent watchdog: started once, kicked once per healthy iteration. */
void hal_watchdog_start(void);
void hal_watchdog_kick(void);
/* 1 if the last reset was caused by the watchdog. */
int hal_reset_was_watchdog(void);
/* A CPU fault (HardFault etc.): valves safe, then reset (board) or stop (PIL). */
void hal_fatal(uint32_t code) __attribute__((noreturn));
/* The end of the program (PIL: exit QEMU with `code`; board: never called). */
void hal_exit(int code) __attribute__((noreturn));

#endif /* PNEUGEN_HAL_H */
