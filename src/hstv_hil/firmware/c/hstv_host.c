hstv_ecu_t hstv_ecu; /* see hstv_host.h */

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
