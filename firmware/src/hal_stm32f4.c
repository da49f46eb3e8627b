/* pneugen rig firmware: the HAL for the STM32F405/F407 board (register level, no vendor library).
 *
 * Wiring (README "Lab"):
 *   PA0  ADC1_IN0  LVDT conditioner output, 0..3.3 V over -range..+range ([sensors] lvdt_range)
 *   PA1  ADC1_IN1  pressure transducer output, 0..3.3 V over 0..pressure_range gauge
 *   PA2  ADC1_IN2  optional ([sensors] base_lvdt): the actuator's LVDT (base motion), as PA0
 *   PB0  output    valve of pipe 0 (high = open), PB1 valve of pipe 1, ... (one pin per pipe)
 *   PA9  USART1_TX telemetry, 115200 8N1 (a boot line naming the model and generated hashes,
 *                  then a binary status frame every 100 samples); PA10 USART1_RX unused
 * Clocks: HSE 8 MHz crystal -> PLL 168 MHz core, AHB 168, APB1 42 (timers 84), APB2 84 MHz.
 * TIM2 interrupts at the model's sample rate; the iteration runs in the main loop after it, and
 * a tick arriving before the iteration ended is a missed deadline. ADC: 12 bits, software
 * started; the LVDT is oversampled 4^(bits-12) times and decimated to PNEUGEN_LVDT_BITS (the
 * full scale is then 2^bits - 2^(bits-12), a gain error of 2^-12 that is below the LVDT's
 * accuracy). IWDG from the 32 kHz LSI at PNEUGEN_FW_WATCHDOG_MS. Iteration length: DWT CYCCNT. */
#include <stdint.h>

#include "fw_id.h"
#include "hal.h"
#include "pneugen_model.h"

#define REG(a) (*(volatile uint32_t *)(a))
/* RCC */
#define RCC_CR REG(0x40023800u)
#define RCC_PLLCFGR REG(0x40023804u)
#define RCC_CFGR REG(0x40023808u)
#define RCC_AHB1ENR REG(0x40023830u)
#define RCC_APB1ENR REG(0x40023840u)
#define RCC_APB2ENR REG(0x40023844u)
#define RCC_CSR REG(0x40023874u)
#define FLASH_ACR REG(0x40023C00u)
#define PWR_CR REG(0x40007000u)
/* GPIO */
#define GPIOA 0x40020000u
#define GPIOB 0x40020400u
#define GPIO_MODER(p) REG((p) + 0x00u)
#define GPIO_OSPEEDR(p) REG((p) + 0x08u)
#define GPIO_BSRR(p) REG((p) + 0x18u)
#define GPIO_AFRH(p) REG((p) + 0x24u)
/* ADC1 */
#define ADC1_SR REG(0x40012000u)
#define ADC1_CR2 REG(0x40012008u)
#define ADC1_SMPR2 REG(0x40012010u)
#define ADC1_SQR1 REG(0x4001202Cu)
#define ADC1_SQR3 REG(0x40012034u)
#define ADC1_DR REG(0x4001204Cu)
#define ADC_CCR REG(0x40012304u)
/* TIM2 */
#define TIM2_CR1 REG(0x40000000u)
#define TIM2_DIER REG(0x4000000Cu)
#define TIM2_SR REG(0x40000010u)
#define TIM2_EGR REG(0x40000014u)
#define TIM2_PSC REG(0x40000028u)
#define TIM2_ARR REG(0x4000002Cu)
#define NVIC_ISER0 REG(0xE000E100u)
/* USART1 */
#define USART1_SR REG(0x40011000u)
#define USART1_DR REG(0x40011004u)
#define USART1_BRR REG(0x40011008u)
#define USART1_CR1 REG(0x4001100Cu)
/* IWDG, DWT, SCB */
#define IWDG_KR REG(0x40003000u)
#define IWDG_PR REG(0x40003004u)
#define IWDG_RLR REG(0x40003008u)
#define DEMCR REG(0xE000EDFCu)
#define DWT_CTRL REG(0xE0001000u)
#define DWT_CYCCNT REG(0xE0001004u)
#define SCB_AIRCR REG(0xE000ED0Cu)

#define TIMER_HZ 84000000u
#define LVDT_CH 0u
#define PRESSURE_CH 1u
#define BASE_LVDT_CH 2u /* PA2: the actuator's LVDT, where [sensors] base_lvdt = true */
#define VALVE_MASK ((1u << PNEUGEN_N_PIPES) - 1u)
#if PNEUGEN_N_PIPES > 8
#error "the board drives at most 8 valves (PB0..PB7)"
#endif

static volatile uint32_t ticks;
static uint32_t seen;
static int late;
static int watchdog_reset;
static uint32_t nreport;

/* ---- USART1: a small transmit ring drained without blocking */
static uint8_t txbuf[128];
static uint32_t tx_head, tx_tail;

static void tx_drain(void) {
  while (tx_tail != tx_head && (USART1_SR & (1u << 7))) {
    USART1_DR = txbuf[tx_tail % sizeof txbuf];
    tx_tail++;
  }
}

static void tx_put(const void *p, uint32_t n) {
  const uint8_t *b = (const uint8_t *)p;
  while (n-- > 0) {
    if (tx_head - tx_tail >= sizeof txbuf) return; /* full: drop (telemetry only) */
    txbuf[tx_head % sizeof txbuf] = *b++;
    tx_head++;
  }
}

static void tx_blocking(const char *s) {
  for (; *s; ++s) {
    while (!(USART1_SR & (1u << 7))) {
    }
    USART1_DR = (uint8_t)*s;
  }
}

static void clocks(void) {
  RCC_CR |= 1u << 16; /* HSE on */
  while (!(RCC_CR & (1u << 17))) {
  }
  RCC_APB1ENR |= 1u << 28; /* PWR */
  PWR_CR |= 1u << 14;      /* voltage scale 1 (168 MHz) */
  FLASH_ACR = 5u | (1u << 8) | (1u << 9) | (1u << 10); /* 5 wait states, prefetch, I/D cache */
  RCC_PLLCFGR = 8u | (336u << 6) | (0u << 16) | (1u << 22) | (7u << 24); /* 8/8*336/2 */
  RCC_CR |= 1u << 24;
  while (!(RCC_CR & (1u << 25))) {
  }
  RCC_CFGR = (5u << 10) | (4u << 13) | 2u; /* APB1 /4, APB2 /2, SYSCLK = PLL */
  while ((RCC_CFGR & (3u << 2)) != (2u << 2)) {
  }
}

void hal_init(void) {
  uint32_t k;
  watchdog_reset = (RCC_CSR >> 29) & 1u;
  RCC_CSR |= 1u << 24; /* clear the reset flags */
  clocks();
  RCC_AHB1ENR |= 3u;                    /* GPIOA, GPIOB */
  RCC_APB2ENR |= (1u << 8) | (1u << 4); /* ADC1, USART1 */
  RCC_APB1ENR |= 1u;                    /* TIM2 */
  /* valves: PB0.. outputs, all in the safe configuration before anything else */
  hal_set_valves(1u << PNEUGEN_SAFE_PIPE);
  for (k = 0; k < PNEUGEN_N_PIPES; ++k)
    GPIO_MODER(GPIOB) = (GPIO_MODER(GPIOB) & ~(3u << (2 * k))) | (1u << (2 * k));
  /* PA0, PA1 (and PA2 with a base LVDT) analog; PA9 AF7 (USART1_TX) */
  GPIO_MODER(GPIOA) |= (3u << 0) | (3u << 2);
#if PNEUGEN_BASE_LVDT
  GPIO_MODER(GPIOA) |= 3u << 4;
#endif
  GPIO_MODER(GPIOA) = (GPIO_MODER(GPIOA) & ~(3u << 18)) | (2u << 18);
  GPIO_AFRH(GPIOA) = (GPIO_AFRH(GPIOA) & ~(0xFu << 4)) | (7u << 4);
  USART1_BRR = (84000000u + 57600u) / 115200u;
  USART1_CR1 = (1u << 13) | (1u << 3);
  /* ADC1: /4 (21 MHz), 15 cycles sampling on channels 0 and 1 (27 cycles, 1.3 us a
   * conversion: the 256 of a 16-bit LVDT reading take about 330 us of the 1 ms period; a DMA
   * scan started by TIM2 would free that time), one conversion per start */
  ADC_CCR = (ADC_CCR & ~(3u << 16)) | (1u << 16);
  ADC1_SMPR2 = (1u << 0) | (1u << 3) | (1u << 6); /* channels 0, 1, 2: 15 cycles */
  ADC1_SQR1 = 0;
  ADC1_CR2 = 1u;
  /* DWT cycle counter */
  DEMCR |= 1u << 24;
  DWT_CYCCNT = 0;
  DWT_CTRL |= 1u;
  tx_blocking("pneugen model ");
  tx_blocking(pneugen_id.model_sha256);
  tx_blocking(" generated ");
  tx_blocking(pneugen_id.generated_sha256);
  tx_blocking(watchdog_reset ? " watchdog-reset\r\n" : "\r\n");
  /* TIM2 at the sample rate */
  TIM2_PSC = 0;
  TIM2_ARR = TIMER_HZ / PNEUGEN_SAMPLE_RATE_HZ - 1u;
  TIM2_EGR = 1u;
  TIM2_SR = 0;
  TIM2_DIER = 1u;
  NVIC_ISER0 = 1u << 28;
  TIM2_CR1 = 1u;
  seen = ticks;
}

void TIM2_IRQHandler(void) {
  TIM2_SR = ~1u;
  ticks++;
}

int hal_wait_sample(void) {
  while (ticks == seen) __asm__ volatile("wfi");
  late = ticks - seen > 1u;
  seen = ticks;
  return 0;
}

static uint32_t adc(uint32_t ch) {
  ADC1_SQR3 = ch;
  ADC1_CR2 |= 1u << 30;
  while (!(ADC1_SR & (1u << 1))) {
  }
  return ADC1_DR & 0xFFFu;
}

static int32_t last_lvdt;

/* an LVDT channel, oversampled 4^(bits-12) times and decimated to PNEUGEN_LVDT_BITS */
static int32_t read_lvdt_channel(uint32_t ch) {
#if PNEUGEN_LVDT_BITS > 12
  uint32_t k, sum = 0;
  for (k = 0; k < (1u << (2 * (PNEUGEN_LVDT_BITS - 12))); ++k) sum += adc(ch);
  return (int32_t)(sum >> (PNEUGEN_LVDT_BITS - 12));
#else
  return (int32_t)(adc(ch) >> (12 - PNEUGEN_LVDT_BITS));
#endif
}

int32_t hal_read_lvdt(void) {
  last_lvdt = read_lvdt_channel(LVDT_CH);
  return last_lvdt;
}

/* the estimator's channel: the actuator's LVDT (PA2) on a rig that has one, else the sprung
 * mass's (the last hal_read_lvdt). A second oversampled reading costs another ~330 us of the
 * 1 ms period at 16 bits. */
int32_t hal_read_measured(void) {
#if PNEUGEN_BASE_LVDT
  return read_lvdt_channel(BASE_LVDT_CH);
#else
  return last_lvdt;
#endif
}

int32_t hal_read_pressure(void) {
  return (int32_t)(adc(PRESSURE_CH) >> (12 - PNEUGEN_PRESSURE_BITS));
}

void hal_set_valves(uint32_t mask) {
  mask &= VALVE_MASK;
  GPIO_BSRR(GPIOB) = mask | ((~mask & VALVE_MASK) << 16);
}

uint32_t hal_counter(void) { return DWT_CYCCNT; }

int hal_deadline_missed(uint32_t start) {
  (void)start;
  return late || ticks != seen;
}

void hal_report(const hal_report_t *r) {
  if (++nreport >= 100u) {
    static const uint8_t sync[2] = {0xA5u, 0x5Au};
    nreport = 0;
    tx_put(sync, 2);
    tx_put(r, sizeof *r);
  }
  tx_drain();
}

void hal_watchdog_start(void) {
  IWDG_KR = 0xCCCCu;
  IWDG_KR = 0x5555u;
  IWDG_PR = 1u; /* LSI / 8: 4 kHz nominal */
  IWDG_RLR = PNEUGEN_FW_WATCHDOG_MS * 4u - 1u;
  IWDG_KR = 0xAAAAu;
}

void hal_watchdog_kick(void) { IWDG_KR = 0xAAAAu; }

int hal_reset_was_watchdog(void) { return watchdog_reset; }

void hal_fatal(uint32_t code) {
  (void)code;
  hal_set_valves(1u << PNEUGEN_SAFE_PIPE);
  __asm__ volatile("dsb" ::: "memory");
  SCB_AIRCR = 0x05FA0004u; /* SYSRESETREQ */
  for (;;) {
  }
}

void hal_exit(int code) {
  (void)code;
  hal_set_valves(1u << PNEUGEN_SAFE_PIPE);
  for (;;) __asm__ volatile("wfi");
}
