/* See hstv_task.h. The checks and the safe mode follow canbus/codec.py Codec.check and
 * canbus/nodes.py EcuNode. */
#include "hstv_task.h"

#include <math.h>

#include "hstv_can.h"

enum { DRIVER = 0, WHEELS = 1, GYRO = 2, COMMAND = 3 };

static const uint32_t IDS[4] = {HSTV_SIM_DRIVER_INPUT_FRAME_ID, HSTV_SIM_WHEEL_ENGINE_FRAME_ID,
                                HSTV_SIM_GYRO_FRAME_ID, HSTV_ECU_COMMAND_FRAME_ID};

/* codec.checksum: 0xFF - ((bytes 0..6 + the identifier's 4 bytes) mod 256) */
static uint8_t checksum(uint32_t id, const uint8_t *data)
{
    unsigned sum = (id & 0xFFu) + ((id >> 8) & 0xFFu) + ((id >> 16) & 0xFFu) + (id >> 24);
    int i;
    for (i = 0; i < 7; i++) sum += data[i];
    return (uint8_t)(0xFFu - (sum & 0xFFu));
}

void hstv_task_init(hstv_task_t *t, const hstv_calibration_t *cal, const hstv_config_t *cfg)
{
    int i;
    hstv_controller_init(&t->controller, cal, cfg);
    for (i = 0; i < 3; i++) t->have[i] = 0;
    for (i = 0; i < 4; i++) t->last_counter[i] = -1;
    t->set_counter = 0;
    t->tx_counter = 0;
    t->cycles_silent = -1; /* the timeout is armed by the first set */
    t->safe_mode = 0;
    t->rejected = 0;
}

static int send_command(hstv_task_t *t, const hstv_command_t *c, hstv_frame_t *out)
{
    struct hstv_ecu_command_t msg;
    hstv_ecu_command_init(&msg);
    msg.pump_command = hstv_ecu_command_pump_command_encode(fmax(-1.0, fmin(1.0, c->pump_h)));
    msg.curvature_req = hstv_ecu_command_curvature_req_encode(
        fmax(-0.32768, fmin(0.32767, c->curvature_req_1_m)));
    msg.gearbox_brake = (uint8_t)(c->gearbox_brake != 0);
    msg.mode = (uint8_t)c->mode;
    msg.fault = (uint8_t)c->fault;
    msg.sensor_counter = (uint8_t)(t->set_counter & 0xF);
    msg.counter = (uint8_t)(t->tx_counter & 0xF);
    t->tx_counter = (t->tx_counter + 1) & 0xF;
    if (hstv_ecu_command_pack(out->data, &msg, sizeof out->data) != 8) return 0;
    out->data[7] = checksum(HSTV_ECU_COMMAND_FRAME_ID, out->data);
    return 1;
}

static int safe_command(hstv_task_t *t, hstv_frame_t *out)
{
    hstv_command_t c;
    c.pump_h = 0.0;
    c.gearbox_brake = 0;
    c.mode = HSTV_TRN_EMERGENCY;
    c.fault = HSTV_SENSOR_FRAMES_TIMEOUT;
    c.curvature_req_1_m = 0.0;
    return send_command(t, &c, out);
}

static void decode(hstv_task_t *t, int which, const uint8_t *data)
{
    hstv_measurements_t *m = &t->m;
    if (which == DRIVER) {
        struct hstv_sim_driver_input_t d;
        hstv_sim_driver_input_unpack(&d, data, 8);
        m->steering_angle_deg = hstv_sim_driver_input_steering_angle_decode(d.steering_angle);
        m->accelerator = hstv_sim_driver_input_accelerator_decode(d.accelerator);
        m->gear = d.gear;
        m->turn_in_place = d.turn_in_place != 0;
    } else if (which == WHEELS) {
        struct hstv_sim_wheel_engine_t w;
        hstv_sim_wheel_engine_unpack(&w, data, 8);
        m->wheel_left_rad_s = hstv_sim_wheel_engine_wheel_speed_left_decode(w.wheel_speed_left);
        m->wheel_right_rad_s =
            hstv_sim_wheel_engine_wheel_speed_right_decode(w.wheel_speed_right);
        m->engine_rad_s = hstv_sim_wheel_engine_engine_speed_decode(w.engine_speed);
        m->sensor_ok = (w.wheel_left_valid ? (unsigned)HSTV_OK_WHEEL_LEFT : 0u) |
                       (w.wheel_right_valid ? (unsigned)HSTV_OK_WHEEL_RIGHT : 0u) |
                       (w.engine_valid ? (unsigned)HSTV_OK_ENGINE : 0u) |
                       (w.gyro_valid ? (unsigned)HSTV_OK_GYRO : 0u);
    } else {
        struct hstv_sim_gyro_t g;
        hstv_sim_gyro_unpack(&g, data, 8);
        m->yaw_rate_rad_s = hstv_sim_gyro_yaw_rate_decode(g.yaw_rate);
    }
}

int hstv_task_rx(hstv_task_t *t, uint32_t id, const uint8_t *data, size_t len, hstv_frame_t *out)
{
    int which, counter, i;
    hstv_command_t c;
    for (which = 0; which < 3 && IDS[which] != id; which++) {
    }
    if (which == 3) return 0; /* not a sensor frame: ignored */
    if (len != 8 || data[7] != checksum(id, data)) {
        t->rejected++;
        return 0;
    }
    counter = data[6] >> 4;
    if (counter == t->last_counter[which]) { /* a frozen sender */
        t->rejected++;
        return 0;
    }
    t->last_counter[which] = counter;
    decode(t, which, data);
    t->have[which] = 1;
    t->counter_of[which] = counter;
    for (i = 0; i < 3; i++)
        if (!t->have[i] || t->counter_of[i] != t->counter_of[0]) return 0;
    for (i = 0; i < 3; i++) t->have[i] = 0;
    t->set_counter = counter;
    t->cycles_silent = 0;
    if (t->safe_mode) {
        if (fabs(t->m.steering_angle_deg) > t->controller.cfg.dead_zone_deg)
            return safe_command(t, out);
        t->safe_mode = 0;
        hstv_controller_reset(&t->controller);
    }
    c = hstv_controller_step(&t->controller, &t->m);
    return send_command(t, &c, out);
}

int hstv_task_10ms(hstv_task_t *t, hstv_frame_t *out)
{
    if (t->cycles_silent < 0) return 0;
    /* saturating just past the timeout: 2^31 silent periods must not wrap to "answering" */
    if (t->cycles_silent <= HSTV_TASK_TIMEOUT_CYCLES) t->cycles_silent++;
    if (t->cycles_silent <= HSTV_TASK_TIMEOUT_CYCLES) return 0;
    t->safe_mode = 1;
    return safe_command(t, out);
}
