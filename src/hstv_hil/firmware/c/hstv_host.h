/* Host-only entry points of the SIL build (not part of the ECU image: firmware export leaves
 * them out). hstv_controller_step_flat is hstv_controller_step on flat arrays, so that a
 * compiled batch loop (hstv_hil.model.coupled) can call the core by its address.
 *   in:  steering_angle_deg, turn_in_place, gear (-1 R, 0 N, 1..n; 99 unknown), accelerator,
 *        wheel_left_rad_s, wheel_right_rad_s, engine_rad_s, yaw_rate_rad_s, sensor_ok
 *   out: pump_h, gearbox_brake, mode, fault, curvature_req_1_m, factor, dw_req_rad_s,
 *        dw_meas_rad_s
 */
#define HSTV_FLAT_IN 9
#define HSTV_FLAT_OUT 8
void hstv_controller_step_flat(hstv_controller_t *c, const double *in, double *out);

/* The ECU image's link address for the A2L (hstv_hil.firmware.a2l reads this symbol from the
 * library): each SIL node's own image answers XCP at these addresses. */
extern hstv_ecu_t hstv_ecu;

/* Host-only benchmark: n sensor frames (8 bytes each) through the bare task (bare) or the
 * ECU image with its XCP slave, timed in C (CLOCK_MONOTONIC); the nanoseconds taken. */
long long hstv_bench_frames(hstv_ecu_t *e, const uint32_t *ids, const uint8_t *data, int n,
                            int bare);
