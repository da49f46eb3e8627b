/* pneugen rig firmware: the HAL for processor-in-the-loop under QEMU (-M netduinoplus2).
 *
 * Transport: ARM semihosting on two named pipes created by the host (pil_to_fw, pil_from_fw in
 * QEMU's working directory), lock-step: one pil_sample_t in, one report out per sample
 * (generated/pneugen_pil_protocol.h). QEMU runs with -icount shift=0, so virtual time advances exactly 1 ns per
 * instruction and TIM2 (a 1 GHz counter in QEMU's STM32F405 model) counts instructions: the
 * HELLO frame carries a calibration (100 nops) that the host checks.
 *
 * Watchdog: SysTick interrupts every ~65k instructions of virtual time; if the loop has not
 * kicked for PNEUGEN_FW_WATCHDOG_MS worth of instructions at PNEUGEN_FW_CPU_HZ, the handler puts
 * the valves safe, reports, and resets the core (SYSRESETREQ), as the board's IWDG would. The
 * reset cause survives in .noinit RAM. This file is never linked into the board image. */
#include <stdint.h>

#include "hal.h"
#include "pneugen_pil_protocol.h"
#include "fw_id.h"
#include "pneugen_model.h"

#define REG(a) (*(volatile uint32_t *)(a))
#define RCC_APB1ENR REG(0x40023840u)
#define TIM2_CR1 REG(0x40000000u)
#define TIM2_EGR REG(0x40000014u)
#define TIM2_CNT REG(0x40000024u)
#define TIM2_PSC REG(0x40000028u)
#define TIM2_ARR REG(0x4000002Cu)
#define SYST_CSR REG(0xE000E010u)
#define SYST_RVR REG(0xE000E014u)
#define SYST_CVR REG(0xE000E018u)
#define SCB_AIRCR REG(0xE000ED0Cu)

#define WDG_INSTRUCTIONS ((uint32_t)((uint64_t)PNEUGEN_FW_CPU_HZ * PNEUGEN_FW_WATCHDOG_MS / 1000u))
#define WDG_MAGIC 0x57444721u

static int fd_in = -1, fd_out = -1;
static pil_sample_t cur;
static uint32_t valves;
static volatile uint32_t last_kick;
static volatile int wdg_on;
static uint32_t reset_flag __attribute__((section(".noinit")));
static int boot_watchdog;

/* ---- semihosting */
static int semihost(int op, void *arg) {
  register int r0 __asm__("r0") = op;
  register void *r1 __asm__("r1") = arg;
  __asm__ volatile("bkpt 0xab" : "+r"(r0) : "r"(r1) : "memory");
  return r0;
}

static int sh_open(const char *name, int len, int mode) {
  uint32_t a[3] = {(uint32_t)(uintptr_t)name, (uint32_t)mode, (uint32_t)len};
  return semihost(0x01, a);
}

static void sh_exit(int code) __attribute__((noreturn));
static void sh_exit(int code) {
  uint32_t a[2] = {0x20026u, (uint32_t)code};
  for (;;) semihost(0x20, a);
}

static void sh_write(const void *buf, uint32_t n) {
  const uint8_t *p = (const uint8_t *)buf;
  while (n > 0) {
    uint32_t a[3] = {(uint32_t)fd_out, (uint32_t)(uintptr_t)p, n};
    int left = semihost(0x05, a);
    if (left < 0 || (uint32_t)left > n) sh_exit(4);
    p += n - (uint32_t)left;
    n = (uint32_t)left;
  }
}

static void sh_read(void *buf, uint32_t n) {
  uint8_t *p = (uint8_t *)buf;
  while (n > 0) {
    uint32_t a[3] = {(uint32_t)fd_in, (uint32_t)(uintptr_t)p, n};
    int left = semihost(0x06, a);
    if (left < 0 || (uint32_t)left > n) sh_exit(4);
    if ((uint32_t)left == n) sh_exit(5); /* end of file: the host went away */
    p += n - (uint32_t)left;
    n = (uint32_t)left;
  }
}

/* one semihosting write per frame (each call is a trap into QEMU: the round trip's cost) */
static void send(uint32_t type, const void *body, uint32_t n) {
  static uint32_t frame[1 + sizeof(pil_hello_t) / 4];
  const uint8_t *b = (const uint8_t *)body;
  uint8_t *f = (uint8_t *)&frame[1];
  uint32_t i;
  frame[0] = type;
  for (i = 0; i < n && i < sizeof frame - 4; ++i) f[i] = b[i];
  sh_write(frame, 4 + i);
}

static void copy64(char *dst, const char *src) {
  int i;
  for (i = 0; i < 64; ++i) dst[i] = src[i];
}

/* ---- HAL */
void hal_init(void) {
  pil_hello_t h;
  uint32_t t0, t1;
  boot_watchdog = reset_flag == WDG_MAGIC;
  reset_flag = 0;
  RCC_APB1ENR |= 1u; /* TIM2 */
  TIM2_PSC = 0;
  TIM2_ARR = 0xFFFFFFFFu;
  TIM2_EGR = 1u;
  TIM2_CR1 = 1u;
  fd_out = sh_open("pil_from_fw", 11, 4); /* "w" */
  fd_in = sh_open("pil_to_fw", 9, 1);     /* "rb" */
  if (fd_out < 0 || fd_in < 0) sh_exit(6);
  /* the calibration reads the counter from assembly, so that the compiler cannot schedule
   * anything between the reads */
  __asm__ volatile("ldr %0, [%2]\n\tldr %1, [%2]" : "=&r"(t0), "=&r"(t1) : "r"(&TIM2_CNT) : "memory");
  h.counter_overhead = t1 - t0;
  __asm__ volatile("ldr %0, [%2]\n\t.rept 100\n\tnop\n\t.endr\n\tldr %1, [%2]"
                   : "=&r"(t0), "=&r"(t1) : "r"(&TIM2_CNT) : "memory");
  h.counter_100_nops = t1 - t0;
  h.version = PIL_VERSION;
  h.sample_rate_hz = PNEUGEN_SAMPLE_RATE_HZ;
  h.n_pipes = PNEUGEN_N_PIPES;
  h.lvdt_bits = PNEUGEN_LVDT_BITS;
  h.pressure_bits = PNEUGEN_PRESSURE_BITS;
  h.startup_samples = PNEUGEN_FW_STARTUP_SAMPLES;
  h.boot_flags = boot_watchdog ? 1u : 0u;
  copy64(h.model_sha256, pneugen_id.model_sha256);
  copy64(h.generated_sha256, pneugen_id.generated_sha256);
  send(PIL_HELLO, &h, sizeof h);
}

int hal_wait_sample(void) {
  sh_read(&cur, sizeof cur);
  if (cur.flags & PIL_STOP) return 1;
  if (cur.flags & PIL_HANG)
    for (;;) __asm__ volatile("nop"); /* the watchdog must end this */
  if (cur.flags & PIL_CPU_FAULT) __asm__ volatile("udf #0");
  return 0;
}

int32_t hal_read_lvdt(void) { return cur.lvdt; }
int32_t hal_read_pressure(void) { return cur.pressure; }
int32_t hal_read_measured(void) { return cur.measured; }
void hal_set_valves(uint32_t mask) { valves = mask; }
uint32_t hal_counter(void) { return TIM2_CNT; }

int hal_deadline_missed(uint32_t start) {
  uint32_t budget = (cur.flags & PIL_TIGHT_DEADLINE) ? 50u : PNEUGEN_FW_SAMPLE_PERIOD_CYCLES;
  return TIM2_CNT - start > budget;
}

void hal_report(const hal_report_t *r) { send(PIL_REPORT, r, sizeof *r); }

void hal_watchdog_start(void) {
  last_kick = TIM2_CNT;
  wdg_on = 1;
  SYST_RVR = 0xFFFFu;
  SYST_CVR = 0;
  SYST_CSR = 7u; /* processor clock, interrupt, enable */
}

void hal_watchdog_kick(void) { last_kick = TIM2_CNT; }

int hal_reset_was_watchdog(void) { return boot_watchdog; }

void SysTick_Handler(void) {
  if (wdg_on && TIM2_CNT - last_kick > WDG_INSTRUCTIONS) {
    hal_report_t r = {0};
    valves = 1u << PNEUGEN_SAFE_PIPE;
    r.seq = cur.seq;
    r.valves = (uint8_t)valves;
    r.faults = 0;
    send(PIL_WATCHDOG, &r, sizeof r);
    reset_flag = WDG_MAGIC;
    __asm__ volatile("dsb" ::: "memory");
    SCB_AIRCR = 0x05FA0004u; /* SYSRESETREQ */
    for (;;) {
    }
  }
}

void hal_fatal(uint32_t code) {
  valves = 1u << PNEUGEN_SAFE_PIPE;
  if (fd_out >= 0) send(PIL_FATAL, &code, sizeof code);
  sh_exit(3);
}

void hal_exit(int code) { sh_exit(code); }
