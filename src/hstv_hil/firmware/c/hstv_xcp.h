/* The ECU image with XCP on CAN (ASAM MCD-1 XCP 1.x, classic CAN: 8-byte frames): the ECU
 * task (hstv_task.h), the calibration page a master writes, the measurements it reads, and a
 * bounded XCP slave (no heap: a fixed DAQ pool). Call hstv_ecu_rx() with every received frame
 * and hstv_ecu_10ms() every 10 ms; each fills out[] with the frames to send now and returns
 * how many (at most HSTV_ECU_MAX_OUT).
 *
 * Memory the master may reach (addresses as in hstv.a2l: the image's link address `base` +
 * the member's offset): the calibration page (read / write) and the signals and names (read).
 * Anything else answers ERR_ACCESS_DENIED. A write lands in the page and reaches the
 * controller, whole, before its next step: never while a master-block download is still
 * arriving, and never if the page no longer describes a valid core (counts out of range:
 * the write is undone and counted in signals.cal_rejected).
 */
#ifndef HSTV_XCP_H
#define HSTV_XCP_H

#include <stddef.h>
#include <stdint.h>

#include "hstv_task.h"

#define HSTV_XCP_CMD_ID 0x7F0 /* master -> ECU, 11-bit: below every J1939 frame's priority */
#define HSTV_XCP_RES_ID 0x7F1 /* ECU -> master: responses, errors and DAQ */
#define HSTV_XCP_MAX_DAQ 4
#define HSTV_XCP_MAX_ODT 24    /* over all DAQ lists */
#define HSTV_XCP_MAX_ENTRY 96  /* over all ODTs */
#define HSTV_XCP_MAX_BS 42     /* frames in a master block: 42 x 6 = 252 bytes */
#define HSTV_ECU_MAX_OUT 25 /* 1 command + HSTV_XCP_MAX_ODT DTOs */

typedef struct {
    uint32_t id; /* HSTV_ECU_COMMAND_FRAME_ID (extended) or HSTV_XCP_RES_ID (11-bit) */
    uint8_t len;
    uint8_t data[8];
} hstv_can_frame_t;

/* What the engineer measures, refreshed after every controller step. Single precision: a
 * DAQ entry holds at most 7 bytes on classic CAN, so a double cannot be sampled. */
typedef struct {
    float k_req_1_m, k_cmd_1_m, factor, correction;
    float dw_req_rad_s, dw_meas_rad_s, p_term_rad_s, integral_rad_s, pump_h;
    float steering_angle_deg, accelerator, wheel_left_rad_s, wheel_right_rad_s;
    float engine_rad_s, yaw_rate_rad_s;
    uint32_t steps, rejected_frames, cal_writes, cal_rejected;
    uint8_t mode, fault, safe_mode, sensor_ok;
    int8_t gear;
    uint8_t turn_in_place, sensor_counter, spare;
} hstv_signals_t;

typedef struct {
    hstv_calibration_t cal;
    hstv_config_t cfg;
} hstv_cal_page_t;

typedef struct {
    uint32_t address;
    uint8_t size;
} hstv_xcp_entry_t;

typedef struct {
    uint16_t first, count; /* into the pool of ODTs or of entries */
} hstv_xcp_range_t;

typedef struct {
    hstv_xcp_range_t odts;
    uint8_t mode, prescaler, countdown, running, selected;
} hstv_xcp_daq_t;

typedef struct {
    uint32_t base;  /* the image's address as the A2L gives it */
    int connected;
    uint32_t mta;
    unsigned block_left; /* bytes still due in a master-block DOWNLOAD */
    int page_dirty;
    uint16_t daq_count, odt_count, entry_count;
    hstv_xcp_daq_t daq[HSTV_XCP_MAX_DAQ];
    hstv_xcp_range_t odt[HSTV_XCP_MAX_ODT]; /* each ODT's entries */
    hstv_xcp_entry_t entry[HSTV_XCP_MAX_ENTRY];
    uint16_t ptr_daq, ptr_odt, ptr_entry;
    int ptr_valid;
    uint16_t timestamp; /* the step event's count: 1 = 10 ms */
} hstv_xcp_t;

typedef struct {
    hstv_task_t task;
    hstv_cal_page_t page;   /* the calibration RAM the master writes */
    hstv_signals_t signals; /* what it reads */
    char names[24];         /* GET_ID's "hstv" at 0, the event's name at 8 */
    hstv_xcp_t xcp;
} hstv_ecu_t;

void hstv_ecu_init(hstv_ecu_t *e, const hstv_calibration_t *cal, const hstv_config_t *cfg,
                   uint32_t base);
int hstv_ecu_rx(hstv_ecu_t *e, uint32_t id, const uint8_t *data, size_t len,
                hstv_can_frame_t *out);
int hstv_ecu_10ms(hstv_ecu_t *e, hstv_can_frame_t *out);

#endif
