/* pneugen PIL protocol (hal_pil.c <-> pneugen/firmware/pil.py), little-endian, fixed frames.
 *
 * host -> firmware, one per sample:  pil_sample_t (20 bytes)
 * firmware -> host: a 4-byte type word, then
 *   PIL_HELLO:    pil_hello_t after boot (before the first sample is read)
 *   PIL_REPORT:   hal_report_t (28 bytes), one per sample
 *   PIL_WATCHDOG: hal_report_t of the stalled iteration, then the firmware resets (a new HELLO)
 *   PIL_FATAL:    uint32 fault code, then QEMU exits with code 3 */
#ifndef PNEUGEN_PIL_PROTOCOL_H
#define PNEUGEN_PIL_PROTOCOL_H

#include <stdint.h>

#define PIL_VERSION 2u
#define PIL_HELLO 0x4C454850u    /* "PHEL" */
#define PIL_REPORT 0x50455250u   /* "PREP" */
#define PIL_WATCHDOG 0x474457u   /* "WDG" */
#define PIL_FATAL 0x4C544146u    /* "FATL" */

/* pil_sample_t.flags */
#define PIL_STOP 0x1u            /* end the run: the firmware exits QEMU with code 0 */
#define PIL_HANG 0x2u            /* test: stall this iteration (the watchdog must reset) */
#define PIL_TIGHT_DEADLINE 0x4u  /* test: a 50-instruction deadline for this iteration */
#define PIL_CPU_FAULT 0x8u       /* test: execute an undefined instruction (HardFault) */

typedef struct {
  uint32_t seq;
  int32_t lvdt;      /* LVDT ADC counts */
  int32_t pressure;  /* pressure ADC counts */
  uint32_t flags;
  int32_t measured;  /* the estimator's channel, LVDT counts (= lvdt on the rig) */
} pil_sample_t;

typedef struct {
  uint32_t version;
  uint32_t sample_rate_hz;
  uint32_t n_pipes;
  uint32_t lvdt_bits;
  uint32_t pressure_bits;
  uint32_t startup_samples;
  uint32_t counter_overhead;   /* counter difference of an empty interval */
  uint32_t counter_100_nops;   /* ... of 100 nops: 100 + overhead when it counts instructions */
  uint32_t boot_flags;         /* bit 0: this boot followed a watchdog reset */
  char model_sha256[64];
  char generated_sha256[64];
} pil_hello_t;

#endif /* PNEUGEN_PIL_PROTOCOL_H */
