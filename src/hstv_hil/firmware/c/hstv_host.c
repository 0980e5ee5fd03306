#include <time.h>

hstv_ecu_t hstv_ecu; /* see hstv_host.h */

long long hstv_bench_frames(hstv_ecu_t *e, const uint32_t *ids, const uint8_t *data, int n,
                            int bare)
{
    static hstv_can_frame_t out[HSTV_ECU_MAX_OUT];
    hstv_frame_t frame;
    struct timespec t0, t1;
    int i;
    clock_gettime(CLOCK_MONOTONIC, &t0);
    for (i = 0; i < n; i++) {
        if (bare)
            (void)hstv_task_rx(&e->task, ids[i], &data[8 * i], 8, &frame);
        else
            (void)hstv_ecu_rx(e, ids[i], &data[8 * i], 8, out);
    }
    clock_gettime(CLOCK_MONOTONIC, &t1);
    return (long long)(t1.tv_sec - t0.tv_sec) * 1000000000LL + (t1.tv_nsec - t0.tv_nsec);
}

/* hstv_host.h: the flat entry point (integers travel as doubles: exact below 2^53) */
void hstv_controller_step_flat(hstv_controller_t *c, const double *in, double *out)
{
    hstv_measurements_t m;
    hstv_command_t r;
    m.steering_angle_deg = in[0];
    m.turn_in_place = (int)in[1];
    m.gear = (int)in[2];
    m.accelerator = in[3];
    m.wheel_left_rad_s = in[4];
    m.wheel_right_rad_s = in[5];
    m.engine_rad_s = in[6];
    m.yaw_rate_rad_s = in[7];
    m.sensor_ok = (unsigned)in[8];
    r = hstv_controller_step(c, &m);
    out[0] = r.pump_h;
    out[1] = r.gearbox_brake;
    out[2] = r.mode;
    out[3] = r.fault;
    out[4] = r.curvature_req_1_m;
    out[5] = c->factor;
    out[6] = c->dw_req_rad_s;
    out[7] = c->dw_meas_rad_s;
}
