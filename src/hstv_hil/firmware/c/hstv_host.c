#include <math.h>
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

/* hstv_host.h: a group's values in the type its calls take */
typedef union {
    double real[HSTV_FMI_GROUP_MAX];
    int integer[HSTV_FMI_GROUP_MAX];
    _Bool boolean[HSTV_FMI_GROUP_MAX];
} fmi_values_t;

static int fmi_io(const hstv_fmi_tick_t *k, int get, int g, fmi_values_t *v)
{
    size_t n = get ? k->get_n[g] : k->set_n[g];
    const uint32_t *vr = get ? k->get_vr[g] : k->set_vr[g];
    if (n == 0) return 0;
    if (k->fmi3) return (get ? k->get3[g] : k->set3[g])(k->component, vr, n, v, n);
    return (get ? k->get2[g] : k->set2[g])(k->component, vr, n, v);
}

int hstv_fmi_tick(const hstv_fmi_tick_t *k, const double *in, double *out, double t, double h,
                  int *call, int *terminated)
{
    fmi_values_t v;
    int g, status, worst = 0;
    size_t i;
    *call = -1;
    *terminated = 0;
    for (g = 0; g < 3; g++) {
        for (i = 0; i < k->set_n[g]; i++) {
            double x = in[k->set_src[g][i]] * k->set_scale[g][i];
            if (g == 0) v.real[i] = x;
            else if (g == 1) v.integer[i] = (int)lround(x);
            else if (k->fmi3) v.boolean[i] = x != 0.0;
            else v.integer[i] = x != 0.0;
        }
        if ((status = fmi_io(k, 0, g, &v)) > worst) worst = status, *call = g;
        if (worst > 1) return worst;
    }
    if (k->fmi3) {
        _Bool event, end, early;
        double last;
        status = k->step3(k->component, t, h, 1, &event, &end, &early, &last);
        *terminated = end;
    } else {
        status = k->step2(k->component, t, h, 1);
    }
    if (status > worst) worst = status, *call = 3;
    if (worst > 1) return worst;
    for (g = 0; g < 3; g++) {
        if ((status = fmi_io(k, 1, g, &v)) > worst) worst = status, *call = 4 + g;
        if (worst > 1) return worst;
        for (i = 0; i < k->get_n[g]; i++) {
            double x = g == 0 ? v.real[i] : g == 1 ? (double)v.integer[i]
                     : k->fmi3 ? (double)v.boolean[i] : (double)v.integer[i];
            out[k->get_dst[g][i]] = x * k->get_scale[g][i];
        }
    }
    return worst;
}
