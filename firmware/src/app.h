/* pneugen rig firmware: the application above the HAL (same source in every build). */
#ifndef PNEUGEN_APP_H
#define PNEUGEN_APP_H

#include <stdint.h>

/* the states APP_STARTUP, APP_RUN, APP_REFUSED and the fault bits APP_FAULT_*: */
#include "pneugen_pil_protocol.h"

void app_init(void);
/* One loop iteration: read, estimate, decide, drive the valves, report. */
void app_iteration(void);

#endif /* PNEUGEN_APP_H */
