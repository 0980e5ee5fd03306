/* The ECU's CAN side around the controller core (the C twin of canbus/nodes.py EcuNode):
 * feed every received frame to hstv_task_rx(), call hstv_task_10ms() every 10 ms; each
 * returns 1 when *out holds an ECU_Command frame (identifier HSTV_ECU_COMMAND_FRAME_ID, 8
 * bytes, extended) to send now. Uses the codec cantools generates from the DBC (hstv_can.h).
 */
#ifndef HSTV_TASK_H
#define HSTV_TASK_H

#include <stddef.h>
#include <stdint.h>

#include "hstv_controller.h"

#define HSTV_TASK_TIMEOUT_CYCLES 3 /* periods without a complete set: safe mode */

typedef struct {
    uint8_t data[8];
} hstv_frame_t;

typedef struct {
    hstv_controller_t controller; /* holds the one copy of the calibration and config */
    int have[3];         /* driver, wheels, gyro frames of the set being collected */
    int counter_of[3];   /* their alive counters */
    int last_counter[4]; /* per message, -1: none yet (repeat detection) */
    hstv_measurements_t m;
    int set_counter;     /* the counter of the last complete set (the echo) */
    int tx_counter;      /* ECU_Command's own alive counter */
    int cycles_silent;   /* 10 ms periods since the last complete set; -1: none yet */
    int safe_mode;
    unsigned long rejected; /* frames with a wrong length, checksum or repeated counter */
} hstv_task_t;

void hstv_task_init(hstv_task_t *t, const hstv_calibration_t *cal, const hstv_config_t *cfg);
int hstv_task_rx(hstv_task_t *t, uint32_t id, const uint8_t *data, size_t len, hstv_frame_t *out);
int hstv_task_10ms(hstv_task_t *t, hstv_frame_t *out);

#endif
